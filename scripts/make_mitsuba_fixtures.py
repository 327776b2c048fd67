"""Renders the tiny Mitsuba 3 fixtures of tests/data/mitsuba/ (the ``aov`` integrator's multi-channel EXR).

Run with Mitsuba 3 (PyPI ``mitsuba``; not a project dependency)::

    python scripts/make_mitsuba_fixtures.py

The scene: a 3 x 2 rectangle facing +z at z = 0 (diffuse, colour ALBEDO) under a constant environment,
seen by a perspective camera at z = 5 looking down -z with a horizontal field of view of FOV_DEG, so the
frame has plane pixels and background pixels. Two frames (the camera does not move: Mitsuba has no motion
AOV), ``aovs = "depth:depth,sh_normal:sh_normal,albedo:albedo"``, box pixel filter, float32; plus
``scene.json`` with the numbers the tests derive the expected passes from.
"""

from __future__ import annotations

import json
from pathlib import Path

import mitsuba as mi

OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "mitsuba"
WIDTH, HEIGHT = 20, 14
FOV_DEG = 60.0
DISTANCE = 5.0
ALBEDO = (0.7, 0.5, 0.3)
FRAMES = (1, 2)


def main() -> None:
    mi.set_variant("scalar_rgb")
    OUT.mkdir(parents=True, exist_ok=True)
    for frame in FRAMES:
        scene = mi.load_dict(
            {
                "type": "scene",
                "integrator": {
                    "type": "aov",
                    "aovs": "depth:depth,sh_normal:sh_normal,albedo:albedo",
                    "image": {"type": "path", "max_depth": 3},
                },
                "sensor": {
                    "type": "perspective",
                    "fov": FOV_DEG,
                    "fov_axis": "x",
                    "to_world": mi.ScalarTransform4f().look_at(
                        origin=[0, 0, DISTANCE], target=[0, 0, 0], up=[0, 1, 0]
                    ),
                    "film": {"type": "hdrfilm", "width": WIDTH, "height": HEIGHT, "rfilter": {"type": "box"}},
                    "sampler": {"type": "independent", "sample_count": 16, "seed": frame},
                },
                "rect": {
                    "type": "rectangle",
                    "to_world": mi.ScalarTransform4f().scale([1.5, 1.0, 1.0]),
                    "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(ALBEDO)}},
                },
                "light": {"type": "constant", "radiance": {"type": "rgb", "value": [0.5, 0.5, 0.5]}},
            }
        )
        mi.render(scene, seed=frame)
        scene.sensors()[0].film().bitmap().write(str(OUT / f"frame_{frame:04d}.exr"))
    (OUT / "scene.json").write_text(
        json.dumps(
            {
                "mitsuba": mi.__version__,
                "width": WIDTH,
                "height": HEIGHT,
                "fov_deg_horizontal": FOV_DEG,
                "plane_distance": DISTANCE,
                "plane_half_size": [1.5, 1.0],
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
