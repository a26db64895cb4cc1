"""pytest plugin: collect the repository root as a plain directory, not a package.

The repository root is itself the Blender add-on package (its ``__init__.py`` does
``from .addon import register, unregister``). pytest would otherwise make it a
``Package`` node and import that ``__init__.py`` (as module ``main`` or whatever the
checkout is called) before any test, which pulls in ``addon`` and ``bpy``. A
root-level conftest.py cannot fix this because pytest imports it through the same
package. This plugin is loaded from pyproject.toml (``-p pytest_rowcol_root`` with
``tools`` on ``pythonpath``).
"""

from pathlib import Path

import pytest

_ROOT = Path(__file__).resolve().parent.parent


@pytest.hookimpl(tryfirst=True)
def pytest_collect_directory(path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    if Path(path).resolve() == _ROOT:
        return pytest.Dir.from_parent(parent, path=path)
    return None


def pytest_configure(config: pytest.Config) -> None:
    # An __init__.py under tests/ would make pytest resolve test modules as parts of the
    # root package again ("main.tests...."), importing the add-on; say so plainly.
    inits = sorted(p for p in (_ROOT / "tests").rglob("__init__.py") if ".venv" not in p.parts)
    if inits:
        listed = ", ".join(str(p.relative_to(_ROOT)) for p in inits)
        config.issue_config_time_warning(
            pytest.PytestConfigWarning(
                f"{listed}: tests/ must not contain __init__.py files -- the repository root is "
                "the add-on package, so pytest would import it (and bpy) to import the tests"),
            stacklevel=2)
