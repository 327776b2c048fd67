"""Camera tensors for one frame: intrinsics, poses and per-pixel rays, via ``kornia.geometry``.

Pixel convention: pixel ``(x, y)`` covers ``[x, x + 1) x [y, y + 1)`` and its centre is ``(x + 0.5, y + 0.5)``
in continuous image coordinates. kornia's helpers index pixels by their centre (``u = x``), so the
intrinsics here are in that index convention: ``cx = (W - 1) / 2``, ``cy = (H - 1) / 2`` put the principal
point at the continuous image centre ``(W / 2, H / 2)``. Motion vectors are differences, identical in both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from kornia.geometry.depth import depth_to_3d_v2
from kornia.geometry.linalg import inverse_transformation, transform_points
from torch import Tensor

from .description import Camera, Vec3

__all__ = ["FrameCamera", "frame_camera", "intrinsics", "look_at_pose"]


def intrinsics(width: int, height: int, fov_y: float, *, dtype=torch.float32, device=None) -> Tensor:
    """Pinhole intrinsics ``(1, 3, 3)`` with square pixels and vertical field of view ``fov_y`` (degrees).

    Example:
        >>> K = intrinsics(64, 48, 90.0)
        >>> K[0, 0, 0].item(), K[0, 0, 2].item(), K[0, 1, 2].item()
        (24.0, 31.5, 23.5)
    """
    focal = 0.5 * height / math.tan(math.radians(fov_y) / 2)
    K = torch.tensor(
        [[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]],
        dtype=dtype,
        device=device,
    )
    return K[None]


def look_at_pose(position: Vec3, look_at: Vec3, up: Vec3, *, dtype=torch.float32, device=None) -> Tensor:
    """``world_from_view`` ``(1, 4, 4)``: view axes x right, y down, z forward (OpenCV), at ``position``.

    Example:
        >>> T = look_at_pose((0, 0, 5), (0, 0, 0), (0, 1, 0))
        >>> T[0, :3, 2].tolist()  # the view's forward axis in world space
        [0.0, 0.0, -1.0]
    """
    eye = torch.tensor(position, dtype=torch.float64)
    forward = torch.tensor(look_at, dtype=torch.float64) - eye
    forward = forward / forward.norm()
    right = torch.linalg.cross(forward, torch.tensor(up, dtype=torch.float64))
    right = right / right.norm()
    down = torch.linalg.cross(forward, right)
    pose = torch.eye(4, dtype=torch.float64)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, down, forward, eye
    return pose.to(dtype=dtype, device=device)[None]


@dataclass(frozen=True)
class FrameCamera:
    """The camera of one frame as tensors.

    Attributes:
        K: intrinsics ``(1, 3, 3)`` (kornia index convention, see the module docstring).
        world_from_view: pose ``(1, 4, 4)``; ``view_from_world`` its inverse.
        position: camera centre in world space ``(3,)``.
        width, height: image size in pixels.
    """

    K: Tensor
    world_from_view: Tensor
    view_from_world: Tensor
    position: Tensor
    width: int
    height: int

    def view_rays(self) -> Tensor:
        """View-space ray directions ``(1, H, W, 3)`` through the pixel centres, scaled to view z = 1.

        A point at linear view depth ``d`` on the ray of a pixel is ``d * ray``.
        """
        ones = torch.ones(1, self.height, self.width, dtype=self.K.dtype, device=self.K.device)
        return depth_to_3d_v2(ones, self.K)

    def world_rays(self) -> Tensor:
        """World-space directions ``(H * W, 3)`` of :meth:`view_rays` (the hit parameter t is view depth)."""
        rays = self.view_rays().reshape(-1, 3)
        return rays @ self.world_from_view[0, :3, :3].T

    def to_view(self, points: Tensor) -> Tensor:
        """World points ``(N, 3)`` -> view space ``(N, 3)``."""
        return transform_points(self.view_from_world, points[None])[0]

    def to_world(self, points: Tensor) -> Tensor:
        """View points ``(N, 3)`` -> world space ``(N, 3)``."""
        return transform_points(self.world_from_view, points[None])[0]


def frame_camera(
    camera: Camera, frame: int, frames: int, width: int, height: int, *, dtype=torch.float32, device=None
) -> FrameCamera:
    """The :class:`FrameCamera` of ``frame`` (of ``frames``) along the camera's path (or its static view).

    Example:
        >>> from torch_ssgi.scenes.description import Camera
        >>> cam = frame_camera(Camera((0, 1, 3), (0, 1, 0)), 0, 1, 32, 24)
        >>> cam.world_rays().shape
        torch.Size([768, 3])
    """
    position, look_at = camera.view_at(frame, frames)
    world_from_view = look_at_pose(position, look_at, camera.up, dtype=dtype, device=device)
    return FrameCamera(
        K=intrinsics(width, height, camera.fov_y, dtype=dtype, device=device),
        world_from_view=world_from_view,
        view_from_world=inverse_transformation(world_from_view),
        position=world_from_view[0, :3, 3].clone(),
        width=width,
        height=height,
    )
