"""Linear view depth from the position AOV, pinned on planes; Mitsuba's own depth AOV is not linear depth."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from render_support import quiet_render

from torch_ssgi.scenes import Camera, Light, Plane, Scene
from torch_ssgi.scenes.camera import intrinsics

W, H, FOV = 21, 15, 50.0


def _plane_scene(normal, point) -> Scene:
    return Scene(
        width=W,
        height=H,
        frames=1,
        camera=Camera(position=(0.0, 0.0, 0.0), look_at=(0.0, 0.0, -1.0), fov_y=FOV),
        light=Light(position=(0.0, 0.0, 1.0), intensity=1.0),  # behind the camera: not in view
        objects=(Plane(point=point, normal=normal),),
    )


def _view_rays() -> np.ndarray:
    """World ray directions (H, W, 3) through the pixel centres with view depth 1 (camera looks down -z)."""
    f = float(intrinsics(W, H, FOV)[0, 0, 0])
    xs = (np.arange(W) + 0.5 - W / 2) / f
    ys = (np.arange(H) + 0.5 - H / 2) / f
    x, y = np.meshgrid(xs, ys)
    return np.stack([x, -y, -np.ones_like(x)], -1)  # view x right, y down, z forward -> world


def test_plane_facing_the_camera_has_constant_depth(mitsuba):
    f = quiet_render(_plane_scene((0, 0, 1), (0, 0, -4.0)), spp=1, reference_spp=1)[0]
    assert f.geometry.all()
    assert torch.allclose(f.depth, torch.full_like(f.depth, 4.0), rtol=1e-5)
    assert torch.allclose(f.normal[0, :, 7, 10], torch.tensor([0.0, 0.0, 1.0]), atol=1e-6)


def test_tilted_plane_gives_the_expected_depth_ramp(mitsuba):
    a = math.radians(30)
    normal, point = (0.0, math.sin(a), math.cos(a)), (0.0, 0.0, -4.0)
    f = quiet_render(_plane_scene(normal, point), spp=1, reference_spp=1)[0]
    rays = _view_rays()
    n, p0 = np.array(normal), np.array(point)
    expected = (p0 @ n) / (rays @ n)  # t along a ray of view depth 1 is the linear depth
    got = f.depth[0, 0].numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-4)  # float32 hit points on a 2000-unit-wide plane
    assert np.ptp(got[:, W // 2]) > 0.5 and np.ptp(got[H // 2]) < 1e-3  # a ramp over rows, flat along one


def test_mitsubas_depth_aov_is_ray_distance_from_the_near_plane_not_linear_depth(mitsuba):
    from torch_ssgi.render import translate
    from torch_ssgi.render._mitsuba import load_mitsuba

    mi, _ = load_mitsuba()
    scene = _plane_scene((0, 0, 1), (0, 0, -4.0))
    image = mi.render(
        mi.load_dict(translate.scene_dict(scene)),
        sensor=translate.gbuffer_sensor(scene, 0),
        integrator=translate.aov_integrator("d:depth"),
        spp=1,
    )
    depth_aov = np.array(image)[..., 0]
    rays = _view_rays()
    cos = 1.0 / np.linalg.norm(rays, axis=-1)  # cos of each ray's angle to the view axis
    euclidean = 4.0 / cos
    np.testing.assert_allclose(depth_aov, euclidean - translate.NEAR_CLIP / cos, rtol=1e-5)
    assert np.abs(depth_aov - 4.0).max() > 0.1  # off-axis it is far from the linear depth (4 everywhere)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_normals_face_the_camera_from_either_side_of_a_plane(mitsuba, side):
    f = quiet_render(_plane_scene((0, 0, side), (0, 0, -3.0)), spp=1, reference_spp=1)[0]
    assert torch.allclose(f.normal[0, 2], torch.ones(H, W), atol=1e-6)  # world +z: towards the camera
