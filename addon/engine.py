"""The RowCol render engine: export the depsgraph, render with core, write Blender's result."""
from __future__ import annotations

import math
import traceback
from collections import OrderedDict

import bpy
import numpy as np

from ..core.errors import RenderCancelled, SceneError
from . import export
from .properties import render_settings

# Summary line of the last render per scene name, for the "Last Render" panel.
_last_stats: dict = {}

# Tensor clustering (core/tensor.py): each chunk's shared clustering, computed when the first of its
# frames renders and used by the others, keyed by file, scene, view layer, chunk and settings (and
# checked against each frame's exported scene); the most recently used CHUNK_PLANS_KEPT are kept.
_chunk_plans: OrderedDict = OrderedDict()
CHUNK_PLANS_KEPT = 4

# Tests set this to True to keep the last (exported scene, settings, output) in `last_render`.
KEEP_LAST_RENDER = False
last_render: dict = {}


def last_stats(scene_name: str) -> str:
    """The stats line of the last RowCol render of the scene called ``scene_name`` ('' if none)."""
    return _last_stats.get(scene_name, "")


def list_render_passes(view_layer):
    """(name, channel ids, type) of each pass RowCol writes for ``view_layer``."""
    yield ("Combined", "RGBA", 'COLOR')
    if view_layer.use_pass_z:
        yield ("Depth", "Z", 'VALUE')
    if view_layer.use_pass_normal:
        yield ("Normal", "XYZ", 'VECTOR')


# Intermediate images while rendering: None = in the interactive UI only (not for `blender -b`,
# the bpy module or animations, where nobody watches and each update costs a result copy).
SHOW_INTERMEDIATE = None


class RowColRenderEngine(bpy.types.RenderEngine):
    bl_idname = 'ROWCOL'
    bl_label = 'RowCol'
    bl_use_preview = False
    bl_use_eevee_viewport = True  # the viewport's Rendered/Material modes draw with EEVEE

    # Blender >= 4.4 creates the RNA data in the base __init__: pass the arguments through.
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)

    def __del__(self):
        parent = getattr(super(), "__del__", None)
        if parent is not None:
            parent()

    # -- Blender callbacks ----------------------------------------------------------------------
    def update_render_passes(self, scene=None, renderlayer=None):
        if scene is None or renderlayer is None:
            return
        for name, channels, kind in list_render_passes(renderlayer):
            self.register_pass(scene, renderlayer, name, len(channels), channels, kind)

    def render(self, depsgraph):
        if self.is_preview:
            return
        try:
            self._render(depsgraph)
        except RenderCancelled:
            self.update_stats("", "RowCol | cancelled")
            # Always hand Blender a result: with write_still, bpy 5.3 crashes on a render that
            # ended no result and reported no error (Blender itself skips saving after Esc).
            self._write_empty(depsgraph)
        except SceneError as e:
            self._error(str(e))
        except Exception as e:  # report it in Blender, keep the details in the console
            traceback.print_exc()
            self._error(f"RowCol failed: {type(e).__name__}: {e} (see the console for details)")

    # -- implementation -------------------------------------------------------------------------
    def _error(self, message: str) -> None:
        if hasattr(self, "error_set"):
            self.error_set(message)
        self.report({'ERROR'}, message)

    def _cancelled(self) -> bool:
        """Esc pressed (polled by core between ray batches)."""
        return bool(self.test_break())

    def _progress(self, fraction, message=""):
        try:
            f = float(fraction)
        except (TypeError, ValueError):
            f = 0.0
        self.update_progress(min(max(f, 0.0), 1.0) if math.isfinite(f) else 0.0)
        if message:
            self.update_stats("", f"RowCol | {message}")

    def _render(self, depsgraph):
        scene = depsgraph.scene
        settings = render_settings(scene)
        problems = settings.validate()
        if problems:
            raise SceneError("RowCol settings out of range: " + "; ".join(problems))

        self.update_stats("", "RowCol | exporting the scene")
        from .bake import Baker  # worlds RowCol cannot evaluate are baked by Blender (addon/bake.py)
        baker = Baker(cancelled=self._cancelled, progress=self._progress, threads=settings.threads)
        exported = export.export_scene(depsgraph, self.camera_override, bake=baker)
        for message in exported.warnings:
            self.report({'WARNING'}, message)
        if self._cancelled():
            raise RenderCancelled()

        from ..core import tensor

        def preview(combined):  # intermediate images in the Image Editor while F12 runs
            self._write_result(depsgraph, combined, window)

        window = None
        show = SHOW_INTERMEDIATE if SHOW_INTERMEDIATE is not None else not bpy.app.background
        if show and not self.is_animation:
            from ..core.gather import render_window
            window = render_window(exported.scene).as_tuple()
        frames = tensor.chunk_frames(scene.frame_current, scene.frame_start, scene.frame_end, scene.frame_step,
                                     settings.frame_chunk) if tensor.applies(settings) else ()
        plan = self._chunk_plan(depsgraph, frames, exported.scene, settings, baker) if len(frames) > 1 else None
        out = tensor.render_frame(exported.scene, settings, plan, frames.index(scene.frame_current) if plan else 0,
                                  progress=self._progress, cancelled=self._cancelled,
                                  image=preview if window is not None else None)
        self._write_result(depsgraph, out.combined, out.window, out.depth, out.normal)
        for message in getattr(out, "warnings", ()) or ():
            self.report({'WARNING'}, str(message))

        out.stats.add_phase("export", exported.counts.get("seconds", 0.0), first=True)  # the stats line: from F12 on
        summary = str(out.stats.summary())
        _last_stats[scene.name] = summary
        self.update_progress(1.0)
        self.update_stats("", summary)
        print(f"RowCol: {summary}")
        if KEEP_LAST_RENDER:
            last_render.clear()
            last_render.update(scene=exported.scene, settings=settings, output=out,
                               warnings=list(exported.warnings))

    def _chunk_plan(self, depsgraph, frames, current, settings, baker):
        """The shared clustering of the tensor chunk ``frames`` that the frame being rendered (its
        exported scene ``current``) falls in: cached, or computed from the chunk's frames, each
        exported at its frame (``RenderEngine.frame_set`` on this render's depsgraph, then back)."""
        from ..core import tensor
        scene = depsgraph.scene
        frame, subframe = scene.frame_current, scene.frame_subframe
        key = (bpy.data.filepath, scene.name, depsgraph.view_layer.name, frames, repr(settings))
        plan = _chunk_plans.get(key)
        if plan is not None and plan.digests[frames.index(frame)] == tensor.scene_digest(current):
            _chunk_plans.move_to_end(key)
            return plan
        scenes = []
        try:
            for t in frames:
                if t != frame:
                    self.update_stats("", f"RowCol | Tensor: exporting frame {t}")
                    self.frame_set(t, 0.0)
                    if self._cancelled():
                        raise RenderCancelled()
                scenes.append(current if t == frame else export.export_scene(depsgraph, self.camera_override,
                                                                              bake=baker).scene)
        finally:
            self.frame_set(frame, subframe)
        plan = tensor.plan_chunk(scenes, settings, frames, self._progress, self._cancelled)
        _chunk_plans[key] = plan
        while len(_chunk_plans) > CHUNK_PLANS_KEPT:
            _chunk_plans.popitem(last=False)
        return plan

    def _write_empty(self, depsgraph):
        _, _, bw, bh = export.border_pixels(depsgraph.scene.render)
        result = self.begin_result(0, 0, max(bw, 1), max(bh, 1), layer=depsgraph.view_layer.name)
        self.end_result(result)

    def _write_result(self, depsgraph, combined, window, depth=None, normal=None):
        """Copy the core image (and passes) into Blender's render result for this view layer.

        Blender's result covers the render border (or the full frame); core's ``window``
        (x0, y0, w, h) says where its arrays sit in the full frame. Both have row 0 at the bottom."""
        render = depsgraph.scene.render
        bx, by, bw, bh = export.border_pixels(render)
        layer_name = depsgraph.view_layer.name
        result = self.begin_result(0, 0, bw, bh, layer=layer_name)
        try:
            rw, rh = result.resolution_x, result.resolution_y
            x0, y0, w, h = (int(v) for v in window)
            # overlap of core's window and Blender's rect, in result coordinates
            ox, oy = x0 - bx, y0 - by
            cx0, cy0 = max(ox, 0), max(oy, 0)
            cx1, cy1 = min(ox + w, rw), min(oy + h, rh)

            def place(src, channels, fill):
                dst = np.full((rh, rw, channels), fill, np.float32)
                if cx1 > cx0 and cy1 > cy0:
                    s = np.asarray(src, np.float32).reshape(h, w, channels)
                    dst[cy0:cy1, cx0:cx1] = s[cy0 - oy:cy1 - oy, cx0 - ox:cx1 - ox]
                return np.ascontiguousarray(dst).ravel()

            layer = next((lay for lay in result.layers if lay.name == layer_name), result.layers[0])
            passes = {}
            for p in layer.passes:
                passes.setdefault(p.name, p)
            sources = {"Combined": (combined, 4, 0.0), "Depth": (depth, 1, 1e10),
                       "Normal": (normal, 3, 0.0)}
            for name, (src, channels, fill) in sources.items():
                p = passes.get(name)
                if p is None or src is None:
                    continue
                p.rect.foreach_set(place(src, channels, fill))
        except BaseException:
            self.end_result(result, cancel=True)
            raise
        self.end_result(result)


classes = (RowColRenderEngine,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
