# RowCol developer targets. `make help` lists them.
#
# Virtual environments (each rebuilt when its requirements file changes):
#   .venv         Python 3.13, bpy 5.3.1 + embreex + OpenEXR + pytest  (dev, demo, tests)
#   .venv-ext     Python 3.13, bpy 5.3.1 + pytest only  (extension smoke test: embreex and
#                 OpenEXR must come from the wheels bundled in the extension zip)
#   .venv-compat  Python 3.11, bpy 5.0.1 + pytest only  (oldest supported Blender)
# plus .cache/compat-site: the cp311 embreex/OpenEXR wheels from wheels/ for this platform,
# unpacked with pip --target. test-compat puts it on PYTHONPATH for everything but the
# smoke test, which must get them from the zip.
# Interpreters are located by tools/find_python.sh (override: ROWCOL_PYTHON313=...,
# ROWCOL_PYTHON311=...).

SHELL := bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := help
.DELETE_ON_ERROR:

VERSION := $(shell sed -n 's/^version = "\(.*\)"/\1/p' blender_manifest.toml)
PLATFORMS := linux_x64 macos_arm64 windows_x64
ZIPS := $(foreach p,$(PLATFORMS),dist/rowcol-$(VERSION)-$(p).zip)

VENV := .venv
VENV_EXT := .venv-ext
VENV_COMPAT := .venv-compat
COMPAT_SITE := .cache/compat-site
PY := $(VENV)/bin/python
BLENDER_EXT := $(VENV)/lib/python3.13/site-packages/bpy/5.3/scripts/addons_core/bl_pkg/cli/blender_ext.py

# Never prompt (CI has no stdin); keep pip quiet about its own version.
export PIP_NO_INPUT := 1
export PIP_DISABLE_PIP_VERSION_CHECK := 1

# Sources that go into the extension zip (see [build] in blender_manifest.toml).
EXT_SOURCES := __init__.py blender_manifest.toml \
	$(shell find addon core -type f -not -path '*/__pycache__/*' -not -name '*.pyc' 2>/dev/null)

.PHONY: help venv venv-ext venv-compat compat-site demo test test-compat lint bench bench-quick bench-solvers bench-scale bench-growth bench-export wheels extension validate clean distclean

help:
	@echo "make demo         render the demo scene (examples/demo.py) with the dev venv"
	@echo "make test         all tests: tests/ in .venv, the extension smoke test in .venv-ext"
	@echo "make lint         ruff over the whole tree (pyproject.toml [tool.ruff]: pyflakes, pycodestyle, import order)"
	@echo "make test-compat  the smoke test, then the rest of tests/, on Python 3.11 + bpy 5.0.1 (.venv-compat)"
	@echo "make bench        error against time, RowCol vs brute force and Cycles on every example scene, and"
	@echo "                  the ray-throughput probe (examples/bench/; ~35 min the first time, references cached)"
	@echo "make bench-quick  the same on small scenes with short sweeps (under 5 minutes)"
	@echo "make bench-solvers  MRCS, visibility clustering and LightSlice on the hall (core only)"
	@echo "make bench-scale  1M lights at 1920x1080 through MRCS: time and peak memory"
	@echo "make bench-growth time and error of every solver on the hall, 1k to 1M lights, 160x120 to 1920x1080"
	@echo "                  (log-log plots in docs/bench/growth_*.png; long renders skipped, see --max-seconds)"
	@echo "make bench-export Blender's depsgraph walk against RowCol's export of 20 000 lights (bpy)"
	@echo "make extension    build dist/rowcol-$(VERSION)-{$(PLATFORMS)}.zip"
	@echo "make wheels       download the bundled embreex/OpenEXR wheels into wheels/"
	@echo "make validate     check blender_manifest.toml with Blender's extension CLI"
	@echo "make venv         create .venv (Python 3.13, pinned in requirements.txt)"
	@echo "make clean        remove dist/, out/ and caches; distclean also wheels/, venvs, $(COMPAT_SITE)"

# --- virtual environments ------------------------------------------------------
# $(call make_venv,DIR,PYTHON-VERSION,REQUIREMENTS): (re)create DIR unless it already
# runs the wanted Python, pip install the pins, then touch DIR/.rowcol-stamp.
define make_venv
	@py="$$(tools/find_python.sh $(2))"; \
	if [ -x $(1)/bin/python ] && [ "$$($(1)/bin/python -c 'import sys; print("%d.%d" % sys.version_info[:2])')" = "$(2)" ]; then \
	  echo "$(1): reusing existing Python $(2) venv"; \
	else \
	  echo "$(1): creating with $$py"; rm -rf $(1); "$$py" -m venv $(1); \
	fi
	$(1)/bin/python -m pip install --quiet -r $(3)
	@touch $(1)/.rowcol-stamp
endef

venv: $(VENV)/.rowcol-stamp
$(VENV)/.rowcol-stamp: requirements.txt
	$(call make_venv,$(VENV),3.13,requirements.txt)

venv-ext: $(VENV_EXT)/.rowcol-stamp
$(VENV_EXT)/.rowcol-stamp: requirements-ext.txt
	$(call make_venv,$(VENV_EXT),3.13,requirements-ext.txt)

venv-compat: $(VENV_COMPAT)/.rowcol-stamp
$(VENV_COMPAT)/.rowcol-stamp: requirements-compat.txt
	$(call make_venv,$(VENV_COMPAT),3.11,requirements-compat.txt)

# The embreex and OpenEXR wheels the zip bundles, as .venv-compat's pip picks them from
# wheels/ for this platform and Python 3.11 (offline, no deps: numpy comes with bpy).
# Rebuilt from scratch when the venv or the wheels change.
compat-site: $(COMPAT_SITE)/.rowcol-stamp
$(COMPAT_SITE)/.rowcol-stamp: $(VENV_COMPAT)/.rowcol-stamp wheels/.rowcol-stamp
	rm -rf $(COMPAT_SITE)
	$(VENV_COMPAT)/bin/python -m pip install --quiet --no-index --find-links wheels --no-deps \
	  --target $(COMPAT_SITE) embreex OpenEXR
	@touch $@

# --- extension -----------------------------------------------------------------
# Wheel list and hashes: blender_manifest.toml and tools/wheels.sha256.
wheels: wheels/.rowcol-stamp
wheels/.rowcol-stamp: blender_manifest.toml tools/wheels.sha256 tools/fetch_wheels.py
	"$$(tools/find_python.sh 3.13)" tools/fetch_wheels.py
	@touch $@

validate: venv
	$(PY) $(BLENDER_EXT) validate .

extension: dist/.rowcol-stamp
dist/.rowcol-stamp: $(VENV)/.rowcol-stamp wheels/.rowcol-stamp $(EXT_SOURCES)
	$(PY) $(BLENDER_EXT) validate .
	@rm -f $(ZIPS) && mkdir -p dist
	$(PY) $(BLENDER_EXT) build --source-dir . --output-dir dist --split-platforms
	$(PY) tools/check_zip.py $(ZIPS)
	@touch $@

# --- running -------------------------------------------------------------------
demo: venv
	$(PY) examples/demo.py

lint: venv
	$(VENV)/bin/ruff check .

bench: venv
	$(PY) examples/bench/error_vs_time.py
	$(PY) examples/bench/rays.py

bench-quick: venv
	$(PY) examples/bench/error_vs_time.py --quick
	$(PY) examples/bench/rays.py --quick

bench-solvers: venv
	$(PY) examples/bench/run.py
	$(PY) examples/bench/solvers.py

bench-scale: venv
	$(PY) examples/bench/scale.py

bench-growth: venv
	$(PY) examples/bench/growth.py

bench-export: venv
	$(PY) examples/bench/export.py

# The smoke test (tests/addon/test_extension_install.py) runs its Blender work in a
# child process on ROWCOL_EXT_PYTHON, a venv without embreex/OpenEXR, so they can only
# come from the zip. ROWCOL_REQUIRE_EXT_TEST=1 turns its "cannot run here" skips into
# failures.
test: venv venv-ext extension
	ROWCOL_EXT_PYTHON="$(CURDIR)/$(VENV_EXT)/bin/python" ROWCOL_REQUIRE_EXT_TEST=1 \
	  $(PY) -m pytest -q tests

# Two pytest runs in .venv-compat (Python 3.11 + bpy 5.0.1):
# 1. the smoke test, its child on this same venv and PYTHONPATH unset, so embreex/OpenEXR
#    can only come from the zip. --noconftest: tests/addon/conftest.py is for the full
#    suite (it may import core, whose embreex/OpenEXR this venv deliberately lacks).
# 2. the rest of tests/ (tests/core and tests/addon), with $(COMPAT_SITE) on PYTHONPATH.
test-compat: venv-compat extension compat-site
	env -u PYTHONPATH ROWCOL_EXT_PYTHON="$(CURDIR)/$(VENV_COMPAT)/bin/python" ROWCOL_REQUIRE_EXT_TEST=1 \
	  $(VENV_COMPAT)/bin/python -m pytest -q --noconftest tests/addon/test_extension_install.py
	PYTHONPATH="$(CURDIR)/$(COMPAT_SITE)" \
	  $(VENV_COMPAT)/bin/python -m pytest -q --ignore=tests/addon/test_extension_install.py tests

clean:
	rm -rf dist out .pytest_cache
	find . -path ./.git -prune -o -path './.venv*' -prune -o -name __pycache__ -type d -print0 \
	  | xargs -0 rm -rf

distclean: clean
	rm -rf wheels $(VENV) $(VENV_EXT) $(VENV_COMPAT) $(COMPAT_SITE)
