"""The camera and the frame: view plane, resolution, render border and pixel filter.

This module owns what core's ``Camera`` and the frame fields of ``Scene`` hold: the camera's
world matrix without scale, the view plane as Blender's BKE_camera_params_compute_viewplane
computes it (at distance 1 for perspective, in metres for orthographic), the thin lens of depth
of field as Cycles reads it (aperture radius from the f-stop, focus distance or focus object,
blades, rotation, ratio), the render size after the resolution percentage, the border
(normalised, and as Blender's render-result rect in pixels) and Cycles' filter width [px].
Unrenderable set-ups raise :class:`SceneError`.
"""
from __future__ import annotations

import numpy as np

from ...core.errors import SceneError
from ...core.gather import border_window
from ...core.scene import Camera

DEFAULT_FILTER_WIDTH = 1.5  # Cycles' default pixel filter width [px], without Cycles settings


def render_size(render) -> tuple[int, int]:
    """(width, height) in pixels after the resolution percentage, as Blender computes it."""
    pct = int(render.resolution_percentage)
    return (int(render.resolution_x) * pct // 100, int(render.resolution_y) * pct // 100)


def border_pixels(render) -> tuple[int, int, int, int]:
    """Blender's render-result rect (x0, y0, w, h) in full-frame pixels, y up (the border, or the
    full frame without one), by Blender's own rounding (``core.gather.border_window``: float32
    products truncated, so a 0.7 border of 120 px ends at 84, not at 83.99999…)."""
    w, h = render_size(render)
    return border_window(render_border(render), w, h).as_tuple()


def camera_viewplane(cam, width, height, aspect_x=1.0, aspect_y=1.0) -> tuple[np.ndarray, bool]:
    """(viewplane (xmin, xmax, ymin, ymax) float32, ortho) like BKE_camera_params_compute_viewplane.

    For a perspective camera the plane is at distance 1 (units of tan); for orthographic it is in
    metres. Sensor fit (AUTO/HORIZONTAL/VERTICAL), shift and pixel aspect are folded in."""
    ortho = cam.type == 'ORTHO'
    fit = cam.sensor_fit
    if ortho:
        pixsize = float(cam.ortho_scale)
    else:
        sensor = float(cam.sensor_height) if fit == 'VERTICAL' else float(cam.sensor_width)
        pixsize = sensor / float(cam.lens)
    ycor = float(aspect_y) / float(aspect_x)
    if fit == 'AUTO':
        horizontal = aspect_x * width >= aspect_y * height
    else:
        horizontal = fit == 'HORIZONTAL'
    viewfac = float(width) if horizontal else ycor * float(height)
    pixsize /= viewfac
    dx = float(cam.shift_x) * viewfac
    dy = float(cam.shift_y) * viewfac
    vp = np.float64([-0.5 * width + dx, 0.5 * width + dx,
                     -0.5 * ycor * height + dy, 0.5 * ycor * height + dy]) * pixsize
    return vp.astype(np.float32), ortho


def export_camera(cam_ob, render) -> Camera:
    """core Camera of an (evaluated) camera object for the scene's render settings: world matrix
    (4, 4) float32 with unit axes (the view ignores object scale), ortho flag, view plane (4,)
    float32 (see :func:`camera_viewplane`), clip start and end [m]. Raises SceneError without a
    camera, for a panoramic one, an empty resolution, a non-finite transform or a zero scale."""
    if cam_ob is None:
        raise SceneError("No camera: add a camera (Add > Camera) and set it as the scene camera "
                         "(Scene Properties > Camera)")
    if cam_ob.type != 'CAMERA':
        raise SceneError(f"The scene camera '{cam_ob.name}' is not a camera object")
    cam = cam_ob.data
    if cam.type == 'PANO':
        raise SceneError(f"Camera '{cam_ob.name}' is panoramic; RowCol renders perspective and "
                         f"orthographic cameras only")
    w, h = render_size(render)
    if w < 1 or h < 1:
        raise SceneError(f"The render resolution {w} × {h} is empty; raise the resolution or "
                         f"its percentage")
    vp, ortho = camera_viewplane(cam, w, h, render.pixel_aspect_x, render.pixel_aspect_y)
    m = np.array(cam_ob.matrix_world, np.float64)
    if not np.all(np.isfinite(m)):
        raise SceneError(f"Camera '{cam_ob.name}' has a non-finite transform")
    norms = np.linalg.norm(m[:3, :3], axis=0)
    if np.any(norms <= 0):
        raise SceneError(f"Camera '{cam_ob.name}' has a zero scale")
    m[:3, :3] /= norms  # the view ignores scale, as in Blender
    return Camera(m.astype(np.float32), ortho, vp, float(cam.clip_start), float(cam.clip_end),
                  **camera_lens(cam, m, ortho))


def camera_lens(cam, matrix: np.ndarray, ortho: bool) -> dict:
    """The thin lens of Camera data ``cam`` (depth of field) as Cycles' Blender sync reads it, as
    keyword arguments of core's Camera: aperture_size [m] = lens [m] / (2 · f-stop), or 1 / (2 ·
    f-stop) for an orthographic camera (f-stop at least 1e-5), 0 without depth of field;
    focal_distance [m] = the Focus Distance, or with a focus object (and bone) its distance along
    the view axis from the camera (``matrix``: (4, 4) camera-to-world without scale), at least
    1e-5; aperture_blades (< 3 = round), aperture_rotation [rad], aperture_ratio."""
    dof = getattr(cam, "dof", None)
    if dof is None or not dof.use_dof:
        return {}
    fstop = max(float(dof.aperture_fstop), 1e-5)
    size = 1.0 / (2.0 * fstop) if ortho else float(cam.lens) * 1e-3 / (2.0 * fstop)
    focus = float(dof.focus_distance)
    target = dof.focus_object
    if target is not None:
        at = np.array(target.matrix_world, np.float64)
        bone = getattr(dof, "focus_subtarget", "")
        pose = getattr(target, "pose", None)
        if bone and pose is not None and pose.bones.get(bone) is not None:
            at = at @ np.array(pose.bones[bone].matrix, np.float64)
        local = np.linalg.solve(matrix, at[:, 3])
        focus = abs(float(local[2]))
    return dict(aperture_size=size, focal_distance=max(focus, 1e-5), aperture_blades=int(dof.aperture_blades),
                aperture_rotation=float(dof.aperture_rotation), aperture_ratio=float(dof.aperture_ratio))



def scene_camera(depsgraph, camera_override=None):
    """The evaluated camera object to render from: ``camera_override`` (the render engine's),
    else the scene camera; None without one."""
    cam_ob = camera_override if camera_override is not None else depsgraph.scene.camera
    if cam_ob is not None:
        cam_ob = cam_ob.evaluated_get(depsgraph) if not cam_ob.is_evaluated else cam_ob
    return cam_ob


def render_border(render) -> tuple[float, float, float, float] | None:
    """The render border (min x, min y, max x, max y) as fractions of the frame, None when off."""
    if not render.use_border:
        return None
    return (float(render.border_min_x), float(render.border_min_y),
            float(render.border_max_x), float(render.border_max_y))


def stored_cycles_settings(scene) -> dict:
    """The Cycles settings ``scene``'s file holds while the Cycles add-on is not registered
    (Blender keeps an add-on's properties as the ID's system properties: enums as their index),
    as {name: value}; {} without any."""
    get = getattr(scene, "bl_system_properties_get", None)
    try:
        stored = get() if get is not None else None
        group = stored.get("cycles") if stored is not None else None
        return dict(group) if group is not None else {}
    except (AttributeError, KeyError, TypeError, ValueError):
        return {}


# Cycles' Film ▸ Pixel Filter ▸ Type items, in its enum's order (a file without the Cycles add-on
# holds the index); RowCol's gather points are spread by Blackman–Harris only.
CYCLES_FILTER_TYPES = ('BOX', 'GAUSSIAN', 'BLACKMAN_HARRIS')


def cycles_filter_type(scene) -> str:
    """Cycles' pixel filter type of ``scene`` ('BOX', 'GAUSSIAN' or 'BLACKMAN_HARRIS', Cycles'
    default), read as :func:`filter_width` reads the width."""
    cycles = getattr(scene, "cycles", None)
    if cycles is not None and hasattr(cycles, "pixel_filter_type"):
        return str(cycles.pixel_filter_type)
    value = stored_cycles_settings(scene).get("pixel_filter_type", 2)
    if isinstance(value, str):
        return value
    try:
        return CYCLES_FILTER_TYPES[int(value)]
    except (TypeError, ValueError, IndexError):
        return 'BLACKMAN_HARRIS'


def filter_warning(scene, warnings) -> None:
    """Name Cycles' filter type in a warning when it is not the Blackman–Harris RowCol renders."""
    kind = cycles_filter_type(scene)
    if kind != 'BLACKMAN_HARRIS':
        warnings.add(f"Pixel filter type {kind.replace('_', ' ').title()} (Film ▸ Pixel Filter, Cycles' "
                     f"setting) is not supported: RowCol spreads samples by Blackman-Harris of the same width")


def filter_width(scene) -> float:
    """The pixel filter width [px] of ``scene``: Cycles' Film ▸ Pixel Filter ▸ Width
    (``scene.cycles.filter_width``, which RowCol's Film ▸ Pixel Filter panel draws too, so both
    engines render a file with the same filter); while the Cycles add-on is disabled, the width
    the file holds for it; DEFAULT_FILTER_WIDTH without either (or for a non-finite or
    non-positive value)."""
    cycles = getattr(scene, "cycles", None)
    if cycles is not None and hasattr(cycles, "filter_width"):
        value = cycles.filter_width
    else:
        value = stored_cycles_settings(scene).get("filter_width", DEFAULT_FILTER_WIDTH)
    try:
        value = float(value)
    except (TypeError, ValueError):
        return DEFAULT_FILTER_WIDTH
    return value if np.isfinite(value) and value > 0 else DEFAULT_FILTER_WIDTH
