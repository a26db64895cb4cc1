#!/usr/bin/env bash
# Print the path of a CPython interpreter of the requested minor version.
#
#   tools/find_python.sh [3.13|3.11]     (default 3.13)
#
# Looks for, in order: $ROWCOL_PYTHON<MM> (e.g. ROWCOL_PYTHON313), `pythonX.Y` on
# PATH, `pyenv which pythonX.Y`, ~/.pyenv/versions/X.Y*/bin/pythonX.Y. Exits 1
# with install instructions when none is found.
set -euo pipefail

want="${1:-3.13}"
case "$want" in
  3.13|3.11) ;;
  *) echo "find_python.sh: unsupported version '$want' (expected 3.13 or 3.11)" >&2; exit 2 ;;
esac
exe="python${want}"
override_var="ROWCOL_PYTHON${want/./}"

is_wanted() {
  # True if "$1" runs and reports exactly the wanted major.minor.
  [ -n "$1" ] && [ -x "$1" ] || return 1
  [ "$("$1" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" = "$want" ]
}

candidates=()
if [ -n "${!override_var:-}" ]; then candidates+=("${!override_var}"); fi
if p="$(command -v "$exe" 2>/dev/null)"; then candidates+=("$p"); fi
if command -v pyenv >/dev/null 2>&1; then
  if p="$(PYENV_VERSION="$(pyenv versions --bare 2>/dev/null | grep -E "^${want//./\\.}(\.|$)" | sort -V | tail -n1)" \
          pyenv which "$exe" 2>/dev/null)"; then
    candidates+=("$p")
  fi
fi
pyenv_root="${PYENV_ROOT:-$HOME/.pyenv}"
for d in $(ls -d "$pyenv_root"/versions/"$want"* 2>/dev/null | sort -V -r); do
  candidates+=("$d/bin/$exe")
done

for c in "${candidates[@]+"${candidates[@]}"}"; do
  if is_wanted "$c"; then
    # Resolve shims (pyenv, asdf) to the real interpreter.
    "$c" -c 'import sys; print(sys.executable)'
    exit 0
  fi
done

cat >&2 <<MSG
error: no Python ${want} interpreter found (looked for \$${override_var}, '${exe}' on PATH,
       pyenv, and ${pyenv_root}/versions/${want}*/bin/${exe}).
Install Python ${want}, for example:
  pyenv install ${want}                        # any OS, https://github.com/pyenv/pyenv
  sudo apt install ${exe} ${exe}-venv  # Debian/Ubuntu (deadsnakes PPA on older releases)
  brew install python@${want}                  # macOS
or point ${override_var}=/path/to/${exe} at one.
MSG
exit 1
