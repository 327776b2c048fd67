"""The ``motion`` effect: backward motion vectors and the disocclusion mask of a moving camera.

For each pixel of the current frame, its surface point (unprojected with the current depth and camera) is
projected into the previous camera: ``prev_pixel = pixel + motion`` (pixels, x then y, pixel centres at
``+0.5``; a difference, so the same in kornia's index convention). The scene's geometry is static, so this is
exact. ``valid`` marks pixels whose point was visible in the previous frame: on screen, in front of the
previous camera, and not hidden there (the previous depth buffer, read at the nearest pixel, agrees with the
point's previous depth within ``depth_tolerance``, relative). Sky pixels move as points at infinity and are
valid where they were sky before. The first frame has no previous frame: zero motion, nothing valid.

All the camera algebra is kornia's: ``depth_to_3d_v2`` (unprojection), ``transform_points``,
``project_points``, and ``remap`` to read the previous depth buffer.
"""

from __future__ import annotations

import torch
from kornia.geometry import create_meshgrid
from kornia.geometry.camera.perspective import project_points
from kornia.geometry.depth import depth_to_3d_v2
from kornia.geometry.linalg import transform_points
from kornia.geometry.transform import remap
from torch import Tensor

from .camera import FrameCamera
from .description import MotionEffect

__all__ = ["SKY_REPROJECTION_DEPTH", "first_frame_motion", "motion_vectors"]

#: Sky pixels are reprojected as points this far away (view depth): rotation-only motion.
SKY_REPROJECTION_DEPTH = 1e6
NEAR = 1e-4


def first_frame_motion(height: int, width: int, *, dtype=torch.float32, device=None) -> tuple[Tensor, Tensor]:
    """Motion ``(1, 2, H, W)`` zeros and valid ``(1, 1, H, W)`` all False: nothing to reproject from."""
    return (
        torch.zeros(1, 2, height, width, dtype=dtype, device=device),
        torch.zeros(1, 1, height, width, dtype=torch.bool, device=device),
    )


def motion_vectors(
    depth: Tensor,
    geometry: Tensor,
    cam: FrameCamera,
    prev_depth: Tensor,
    prev_geometry: Tensor,
    prev_cam: FrameCamera,
    config: MotionEffect,
) -> tuple[Tensor, Tensor]:
    """Backward motion vectors and the valid (not disoccluded) mask of the current frame.

    Args:
        depth: current linear view depth ``(1, 1, H, W)``; geometry: ``(1, 1, H, W)`` bool, False on sky.
        cam: the current camera.
        prev_depth, prev_geometry: the previous frame's depth and geometry mask, same shapes.
        prev_cam: the previous camera.
        config: the motion effect (``depth_tolerance``).

    Returns:
        ``motion`` ``(1, 2, H, W)`` (x, y pixels; ``prev_pixel = pixel + motion``) and ``valid``
        ``(1, 1, H, W)`` bool.

    Example:
        >>> from torch_ssgi.scenes.description import Camera, MotionEffect
        >>> from torch_ssgi.scenes.camera import frame_camera
        >>> a = frame_camera(Camera((0, 0, 5), (0, 0, 0)), 0, 1, 32, 24)
        >>> b = frame_camera(Camera((0.1, 0, 5), (0.1, 0, 0)), 0, 1, 32, 24)
        >>> d, g = torch.full((1, 1, 24, 32), 5.0), torch.ones(1, 1, 24, 32, dtype=torch.bool)
        >>> motion, valid = motion_vectors(d, g, b, d, g, a, MotionEffect())
        >>> round(motion[0, 0, 12, 16].item(), 3), round(motion[0, 1, 12, 16].item(), 3)  # camera moved right
        (0.659, 0.0)
    """
    _, _, H, W = depth.shape
    far = torch.full_like(depth, SKY_REPROJECTION_DEPTH)
    d = torch.where(geometry, depth, far)
    points = depth_to_3d_v2(d[:, 0], cam.K).reshape(1, -1, 3)
    prev_points = transform_points(prev_cam.view_from_world, transform_points(cam.world_from_view, points))
    z_prev = prev_points[..., 2]
    in_front = z_prev > NEAR
    safe = torch.where(in_front[..., None], prev_points, torch.ones_like(prev_points))
    uv = project_points(safe, prev_cam.K).reshape(1, H, W, 2)
    grid = create_meshgrid(H, W, normalized_coordinates=False, device=depth.device, dtype=depth.dtype)
    motion = (uv - grid).permute(0, 3, 1, 2)

    u, v = uv[..., 0], uv[..., 1]
    on_screen = (u >= -0.5) & (u < W - 0.5) & (v >= -0.5) & (v < H - 0.5) & in_front.reshape(1, H, W)
    prev_finite = torch.where(prev_geometry, prev_depth, torch.zeros_like(prev_depth))
    guides = torch.cat([prev_finite, prev_geometry.to(depth.dtype)], dim=1)
    seen = remap(guides, u, v, mode="nearest", padding_mode="border", align_corners=True)
    seen_depth, seen_geometry = seen[:, 0], seen[:, 1] > 0.5
    z = z_prev.reshape(1, H, W)
    same_surface = geometry[:, 0] & seen_geometry & ((seen_depth - z).abs() <= config.depth_tolerance * z)
    both_sky = ~geometry[:, 0] & ~seen_geometry
    valid = on_screen & (same_surface | both_sky)
    motion = torch.where(in_front.reshape(1, 1, H, W), motion, torch.zeros_like(motion))
    return motion, valid[:, None]
