"""Depsgraph → :class:`core.scene.Scene`: geometry, materials, lights, world and camera.

Everything Blender-specific about reading a scene lives in this package, so ``core`` sees only numpy
arrays in world space and Cycles' units (docs/architecture.md §3). :func:`export_scene` walks the
depsgraph's object instances and hands each datablock to the module that owns it, all sharing one
:class:`~.context.ExportContext` (warnings, texture and material tables, mesh cache):

- ``nodes``: following node links, constant inputs
- ``images``: image pixels, colour spaces, the texture table, Image Texture inputs
- ``materials``: closures and their Mix / Add Shader algebra, the Principled lobe, the material table
- ``mesh``: each evaluated mesh read once (``foreach_get``) with its UVs; instances grouped by
  mesh, transformed to world space per group and concatenated
- ``hair``: Curves objects and particle hair as thin tubes of triangles, under a triangle budget
- ``lights``: light objects in Cycles' units, each light datablock read once, all instances
  transformed at once
- ``world``: the world colour or environment map, the Mapping node's rotation
- ``camera``: camera, view plane, render size and border, pixel filter

Triangles are cleaned by the one rule of ``core.geometry``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

from ...core.geometry import clean_triangles
from ...core.scene import Scene
from .camera import (
    border_pixels,
    camera_viewplane,
    export_camera,
    filter_warning,
    filter_width,
    render_border,
    render_size,
    scene_camera,
)
from .context import ExportContext
from .hair import HairExport
from .images import MISSING_TEXTURE, read_image, texture_color
from .lights import OMNI_SPOT_SIZE, LightLists
from .materials import DEFAULT_ALBEDO, LAMBERT, MIX_SHADERS, material_albedo_emission, object_materials, principled_lobe
from .mesh import (
    GEOMETRY_TYPES,
    UNSUPPORTED_TYPES,
    InstanceGroups,
    object_flags,
    object_mesh,
    object_uvs,
    read_mesh,
    read_uvs,
    report_cleaning,
)
from .world import WorldExport, export_world, world_color, world_pixel_angle

__all__ = ["export_scene", "ExportResult", "ExportContext", "render_size", "border_pixels", "render_border",
           "camera_viewplane", "export_camera", "export_world", "world_color", "WorldExport", "read_image",
           "texture_color", "material_albedo_emission", "principled_lobe", "read_mesh", "read_uvs",
           "clean_triangles", "DEFAULT_ALBEDO", "LAMBERT", "MISSING_TEXTURE", "MIX_SHADERS", "GEOMETRY_TYPES",
           "OMNI_SPOT_SIZE"]


@dataclass
class ExportResult:
    """What :func:`export_scene` produced.

    scene: the core scene
    warnings: user-facing messages (each once), for ``RenderEngine.report({'WARNING'}, ...)``
    counts: numbers for the log: instances, meshes read, triangles, lights, seconds
    """
    scene: Scene
    warnings: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)


def export_scene(depsgraph, camera_override=None, bake=None) -> ExportResult:
    """Read the evaluated scene of ``depsgraph`` into a core :class:`Scene`.

    camera_override: evaluated camera object to use instead of ``scene.camera`` (the render
    engine's ``camera_override``). bake: an ``addon.bake.Baker`` that bakes the worlds RowCol
    cannot evaluate with Blender (the render engine passes one); None keeps their fallbacks.
    Raises :class:`SceneError` with a user-facing message when the scene cannot be rendered at
    all (no camera, empty resolution)."""
    t0 = time.perf_counter()
    scene = depsgraph.scene
    render = scene.render
    camera = export_camera(scene_camera(depsgraph, camera_override), render)

    ctx = ExportContext()
    lights = LightLists(ctx.warnings)
    groups = InstanceGroups()
    hair = HairExport(ctx, depsgraph)
    unsupported = set()
    for inst in depsgraph.object_instances:  # the one walk: each instance's object read only as needed
        ob = inst.object
        kind = ob.type
        if kind == 'LIGHT':  # the most numerous kind in a many-light scene: the fewest reads
            if inst.show_self and not ob.hide_render:
                lights.add(ob, inst.matrix_world)
            continue
        if ob.hide_render:
            continue
        if hair.add(ob, inst, groups):  # a Curves object; particle hair shows even when its emitter does not
            continue
        if not inst.show_self:
            continue
        if kind not in GEOMETRY_TYPES:
            if kind in UNSUPPORTED_TYPES:
                unsupported.add(kind.lower())
            continue
        key, md = object_mesh(ctx, ob)
        if md is None:
            continue
        ctx.removed += md.removed
        ctx.repaired += md.repaired
        if len(md.triangles) == 0:
            continue
        slot_index = tuple(ctx.materials.index(m) for m in
                           object_materials(ob, ob.data if kind == 'MESH' else None)) or (0,)
        uv = object_uvs(ctx, ob, key, md, tuple(ctx.materials.uv_map(i) for i in slot_index))
        groups.add(key, slot_index, ob, uv, inst.matrix_world, flags=object_flags(inst, depsgraph.view_layer))

    hair.build()
    geometry = groups.build(ctx)
    report_cleaning(ctx.warnings, ctx.removed, ctx.repaired)
    if unsupported:
        ctx.warnings.add(f"Skipped object types RowCol does not render yet: {', '.join(sorted(unsupported))}")
    layer_cycles = getattr(depsgraph.view_layer, "cycles", None)
    if getattr(layer_cycles, "use_pass_shadow_catcher", False) and geometry.shadow_catcher.any():
        ctx.warnings.add("The Shadow Catcher pass (View Layer ▸ Passes ▸ Light) is not written: RowCol's Combined "
                         "holds the catcher's shadows in its alpha, as Cycles' Combined does without that pass")
    if getattr(render, "use_motion_blur", False):
        at = {'START': "start", 'END': "end"}.get(getattr(render, "motion_blur_position", 'CENTER'), "centre")
        ctx.warnings.add(f"Motion blur (Render Properties ▸ Motion Blur) is not supported: RowCol renders the scene "
                         f"as it is at the current frame (the shutter's {at}), without blur")
    filter_warning(scene, ctx.warnings)
    points, suns, areas = lights.build()
    world = export_world(scene.world, ctx.warnings, ctx.textures, bake=bake,
                         frame=scene.frame_current + scene.frame_subframe,
                         pixel_angle=world_pixel_angle(camera, render_size(render)))

    core_scene = Scene(
        vertices=geometry.vertices, triangles=geometry.triangles, corner_normals=geometry.corner_normals,
        material_index=geometry.material_index, camera_visible=geometry.camera_visible,
        casts_shadow=geometry.casts_shadow, holdout=geometry.holdout, shadow_catcher=geometry.shadow_catcher,
        materials=ctx.materials.materials(), point_lights=points,
        sun_lights=suns, area_lights=areas, world_color=world.color, uv=geometry.uv,
        textures=ctx.textures.textures, world_texture=world.texture, world_strength=world.strength,
        world_rotation=world.rotation, camera=camera, resolution=render_size(render),
        border=render_border(render), film_transparent=bool(render.film_transparent),
        filter_width=filter_width(scene))
    counts = dict(instances=groups.instances,
                  meshes=sum(1 for md in ctx.meshes.values() if md is not None and len(md.triangles)),
                  triangles=len(geometry.triangles), point_lights=len(points), sun_lights=len(suns),
                  area_lights=len(areas), materials=len(ctx.materials.names), **hair.counts,
                  seconds=time.perf_counter() - t0)
    return ExportResult(core_scene, list(ctx.warnings), counts)
