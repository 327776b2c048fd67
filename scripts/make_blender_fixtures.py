"""Renders the tiny Blender Cycles fixtures of tests/data/blender/ with known camera motion.

Run with Blender as a Python module (PyPI ``bpy`` 5.0.1 needs Python 3.11; not a project dependency)::

    python -m venv /tmp/bpyenv && /tmp/bpyenv/bin/pip install bpy==5.0.1
    /tmp/bpyenv/bin/python scripts/make_blender_fixtures.py

The scene: a 4 x 3 plane facing +z at z = 0 (diffuse, colour ALBEDO), seen by a perspective camera looking
down -z from z = 5 (field of view FOV_DEG across the 24 px width) against a grey world, so the frame has
plane pixels and background pixels. The camera moves by STEP (x right, y up) every frame, linearly (also
before the first and after the last frame, so every Vector pass sees the same motion). Three frames are
written as multi-layer EXR (half float, ZIP), view layer "ViewLayer", passes Combined, Depth, Normal,
Vector, DiffCol and DiffInd, plus ``scene.json`` with the numbers the tests derive the expected passes from.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from pathlib import Path

import bpy

OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "blender"
WIDTH, HEIGHT = 24, 16
FOV_DEG = 50.0
DISTANCE = 5.0
STEP = (0.25, 0.15)  # camera motion per frame: x right, y up (scene units)
ALBEDO = (0.8, 0.4, 0.2)
FRAMES = (1, 2, 3)


def main() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 16
    scene.cycles.use_denoising = False
    scene.render.use_motion_blur = False  # the Vector pass needs it off
    scene.render.resolution_x, scene.render.resolution_y = WIDTH, HEIGHT
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.frame_start, scene.frame_end = FRAMES[0], FRAMES[-1]

    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.3, 0.3, 0.3, 1.0)
    scene.world = world

    bpy.ops.mesh.primitive_plane_add(size=1.0, location=(0.0, 0.0, 0.0))
    plane = bpy.context.active_object
    plane.scale = (4.0, 3.0, 1.0)
    material = bpy.data.materials.new("Albedo")
    material.use_nodes = True
    material.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (*ALBEDO, 1.0)
    material.node_tree.nodes["Principled BSDF"].inputs["Roughness"].default_value = 1.0
    plane.data.materials.append(material)

    camera_data = bpy.data.cameras.new("Camera")
    camera_data.lens_unit = "FOV"
    camera_data.sensor_fit = "HORIZONTAL"
    camera_data.angle = math.radians(FOV_DEG)
    camera = bpy.data.objects.new("Camera", camera_data)
    scene.collection.objects.link(camera)
    scene.camera = camera
    for frame in FRAMES:
        k = frame - FRAMES[0]
        camera.location = (STEP[0] * k, STEP[1] * k, DISTANCE)
        camera.rotation_euler = (0.0, 0.0, 0.0)  # looks down -z, x right, y up
        camera.keyframe_insert("location", frame=frame)
    action = camera.animation_data.action
    curves = getattr(action, "fcurves", None)
    if curves is None:  # Blender 5: layered actions
        curves = [
            c
            for layer in action.layers
            for strip in layer.strips
            for bag in strip.channelbags
            for c in bag.fcurves
        ]
    for curve in curves:
        curve.extrapolation = "LINEAR"
        for point in curve.keyframe_points:
            point.interpolation = "LINEAR"

    light = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    light.data.energy = 3.0
    light.rotation_euler = (0.3, 0.2, 0.0)
    scene.collection.objects.link(light)

    layer = scene.view_layers[0]
    layer.name = "ViewLayer"
    for flag in (
        "use_pass_z",
        "use_pass_normal",
        "use_pass_vector",
        "use_pass_diffuse_color",
        "use_pass_diffuse_indirect",
    ):
        setattr(layer, flag, True)

    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "MULTI_LAYER_IMAGE"
    settings.file_format = "OPEN_EXR_MULTILAYER"
    settings.color_depth = "16"
    settings.exr_codec = "ZIP"

    tmp = Path(tempfile.mkdtemp())
    scene.render.filepath = str(tmp / "frame_####")
    bpy.ops.render.render(animation=True)
    OUT.mkdir(parents=True, exist_ok=True)
    for frame in FRAMES:
        shutil.copy(tmp / f"frame_{frame:04d}.exr", OUT / f"frame_{frame:04d}.exr")
    focal_px = (WIDTH / 2) / math.tan(math.radians(FOV_DEG) / 2)
    (OUT / "scene.json").write_text(
        json.dumps(
            {
                "blender": bpy.app.version_string,
                "width": WIDTH,
                "height": HEIGHT,
                "fov_deg_horizontal": FOV_DEG,
                "focal_px": focal_px,
                "plane_distance": DISTANCE,
                "plane_half_size": [2.0, 1.5],
                "camera_step_per_frame_xy_up": list(STEP),
                "albedo": list(ALBEDO),
                "frames": list(FRAMES),
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
