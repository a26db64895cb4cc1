"""The temple of ``temple.py`` built in Blender (the bpy module) and rendered with Cycles: the
"Cycles converged" reference of ``examples/bench/temple.py``.

    python examples/scenes/temple_blend.py out.npy [--width 320 --height 240] [--samples 1024] [--seed 1]
        [--save temple.blend]

The same triangles, Diffuse BSDF materials of the same albedo, a sun of the same strength and
direction (angle 0), the same gradient sky as an Environment Texture (a float image, so Blender
reads it as linear), the same camera (vertical sensor fit, the same vertical field of view).
Cycles: one diffuse bounce (max_bounces = diffuse_bounces = 1, every other bounce 0), no
denoising, no adaptive sampling, no light threshold or sample clamping, a 0.01 px pixel filter
(the pixel centre, as RowCol's one gather point per pixel). Writes the linear RGB image (h, w, 3)
float32, row 0 at the bottom (RowCol's order), as .npy and prints the render time.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import temple  # noqa: E402


def build(width=320, height=240):
    """Reset bpy to an empty file and build the temple; returns the bpy scene."""
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    v, t, m = temple.geometry()
    for k, (name, colour) in enumerate(temple.MATERIALS):
        sel = t[m == k]
        used, inverse = np.unique(sel, return_inverse=True)
        me = bpy.data.meshes.new(name)
        me.from_pydata(v[used].tolist(), [], inverse.reshape(-1, 3).tolist())
        me.update()
        mat = bpy.data.materials.new(name)
        if mat.node_tree is None:
            mat.use_nodes = True
        tree = mat.node_tree
        tree.nodes.clear()
        out = tree.nodes.new('ShaderNodeOutputMaterial')
        bsdf = tree.nodes.new('ShaderNodeBsdfDiffuse')
        bsdf.inputs['Color'].default_value = (*colour, 1.0)
        tree.links.new(bsdf.outputs[0], out.inputs['Surface'])
        me.materials.append(mat)
        ob = bpy.data.objects.new(name, me)
        scene.collection.objects.link(ob)
    # sun: its local −Z travels along −toward
    from mathutils import Vector
    sun = bpy.data.lights.new("Sun", 'SUN')
    sun.energy = temple.SUN_STRENGTH
    sun.angle = 0.0
    sun_ob = bpy.data.objects.new("Sun", sun)
    sun_ob.rotation_euler = Vector(-temple.sun_toward()).to_track_quat('-Z', 'Y').to_euler()
    scene.collection.objects.link(sun_ob)
    # sky: the same equirectangular image
    sky = temple.sky_image()
    h, w = sky.shape[:2]
    im = bpy.data.images.new("Sky", w, h, alpha=False, float_buffer=True)
    im.pixels.foreach_set(np.concatenate([sky, np.ones((h, w, 1), np.float32)], 2).ravel())
    im.update()
    im.pack()
    world = bpy.data.worlds.new("World")
    if world.node_tree is None:
        world.use_nodes = True
    tree = world.node_tree
    tree.nodes.clear()
    out = tree.nodes.new('ShaderNodeOutputWorld')
    bg = tree.nodes.new('ShaderNodeBackground')
    env = tree.nodes.new('ShaderNodeTexEnvironment')
    env.image = im
    env.interpolation = 'Linear'
    tree.links.new(env.outputs['Color'], bg.inputs['Color'])
    tree.links.new(bg.outputs[0], out.inputs['Surface'])
    scene.world = world
    # camera: core's look_at camera, vertical field of view
    cam_core = temple.camera(width, height)
    cam = bpy.data.cameras.new("Camera")
    cam.sensor_fit = 'VERTICAL'
    vp = cam_core.viewplane
    cam.angle_y = 2 * np.arctan(float(vp[3]))
    cam.clip_start, cam.clip_end = 0.01, 1000.0
    cam_ob = bpy.data.objects.new("Camera", cam)
    from mathutils import Matrix
    cam_ob.matrix_world = Matrix(cam_core.matrix.astype(np.float64).tolist())
    scene.collection.objects.link(cam_ob)
    scene.camera = cam_ob
    return scene


def render_cycles(scene, samples=1024, seed=1, threads=2) -> tuple[np.ndarray, float]:
    """(linear RGB (h, w, 3) float32, row 0 at the bottom; seconds) of a Cycles render, one bounce."""
    import bpy
    import OpenEXR
    scene.render.engine = 'CYCLES'
    c = scene.cycles
    c.device = 'CPU'
    c.samples = samples
    c.seed = seed
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.light_sampling_threshold = 0.0
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
    c.max_bounces = c.diffuse_bounces = 1
    c.glossy_bounces = c.transmission_bounces = c.volume_bounces = c.transparent_max_bounces = 0
    c.pixel_filter_type = 'BLACKMAN_HARRIS'
    c.filter_width = 0.01
    scene.view_settings.view_transform = 'Standard'
    scene.render.threads_mode = 'FIXED'
    scene.render.threads = threads
    im = scene.render.image_settings
    if hasattr(im, "media_type"):
        im.media_type = 'IMAGE'
    im.file_format = 'OPEN_EXR'
    im.color_depth = '32'
    im.color_mode = 'RGB'
    path = os.path.join(tempfile.mkdtemp(prefix="temple-cycles-"), "cycles.exr")
    scene.render.filepath = path
    t = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    sec = time.perf_counter() - t
    with OpenEXR.File(path, separate_channels=True) as f:
        ch = f.parts[0].channels
        img = np.stack([np.asarray(ch[k].pixels, np.float32) for k in "RGB"], -1)[::-1].copy()
    return img, sec


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("output")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--save", help="also save the .blend")
    a = ap.parse_args()
    sc = build(a.width, a.height)
    if a.save:
        import bpy
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(a.save))
    img, sec = render_cycles(sc, a.samples, a.seed, a.threads)
    np.save(a.output, img)
    print(f"cycles {a.width}x{a.height} {a.samples} spp seed {a.seed}: {sec:.1f} s -> {a.output}")
