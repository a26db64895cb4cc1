# SPDX-License-Identifier: GPL-3.0-or-later
"""RowCol: Blender extension entry point (the render engine lives in ``addon/``)."""

from .addon import register, unregister

__all__ = ["register", "unregister"]
