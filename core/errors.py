"""Exceptions with messages meant for the user (shown in Blender's report bar or the CLI)."""


class SceneError(ValueError):
    """The scene or the settings cannot be rendered; the message says why and what to change."""


class RenderCancelled(Exception):
    """The user cancelled the render (Esc in Blender); raised between ray batches."""
