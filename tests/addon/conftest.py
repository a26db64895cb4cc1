"""Fixtures for the add-on tests, which run inside the ``bpy`` module.

``BLENDER_USER_RESOURCES`` points at a fresh temporary folder before ``bpy`` is first imported,
so no user preferences, startup file or installed extensions leak in. The repository is imported
as the package ``rowcol`` (the same layout Blender sees when it installs the extension) and its
add-on registered once per session; each test starts from an empty factory scene.
"""
import os
import shutil
import sys
import tempfile

import pytest

sys.path.insert(0, os.path.dirname(__file__))

if "bpy" not in sys.modules:
    _USER_RESOURCES = tempfile.mkdtemp(prefix="rowcol-blender-user-")
    os.environ["BLENDER_USER_RESOURCES"] = _USER_RESOURCES
else:  # bpy came first (another conftest or plugin): keep whatever it was started with
    _USER_RESOURCES = None


@pytest.fixture(scope="session")
def rowcol():
    """The repository imported as package ``rowcol``, its add-on registered."""
    import addon_util

    pkg = addon_util.load_package()
    addon_util.ensure_registered()
    yield pkg
    addon_util.ensure_unregistered()


@pytest.fixture
def empty_scene(rowcol):
    """A factory-empty scene rendered with ROWCOL at a small resolution."""
    import addon_util

    scene = addon_util.reset_scene()
    yield scene


@pytest.fixture
def keep_last_render(rowcol):
    """Make the engine keep its last exported scene, settings and output for inspection."""
    from rowcol.addon import engine

    engine.KEEP_LAST_RENDER = True
    engine.last_render.clear()
    yield engine.last_render
    engine.KEEP_LAST_RENDER = False
    engine.last_render.clear()


def pytest_sessionfinish(session, exitstatus):
    if _USER_RESOURCES:
        shutil.rmtree(_USER_RESOURCES, ignore_errors=True)
