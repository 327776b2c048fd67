"""The wgpu path of torch_ssgi: the WGSL passes as the seed's host structs, and tensor-level runners.

Needs the ``wgpu`` extra (``pip install torch-ssgi[wgpu]``) and an adapter; a software one is Mesa's
lavapipe (``apt-get install mesa-vulkan-drivers``). ``import torch_ssgi`` never imports this package.

* Seed structs (textures and encoders are the caller's): :class:`BilateralBlur`,
  :class:`TemporalAccumulation`.
* Tensors in, tensors out: :func:`bilateral_blur`, :class:`TensorBilateralBlur`,
  :class:`TensorTemporalAccumulation`.
* The moving mode (reprojection, history length, clamping; ``C <= 4``): the host struct
  :class:`ReprojectingTemporalAccumulation` and :class:`TensorReprojectingTemporalAccumulation`, which
  takes the torch module's ``forward(current, motion=, depth=, normal=)`` (and its seed mode without them).
* :func:`get_device` gets the shared device (``power_preference="high-performance"``).
"""

try:
    import wgpu as _wgpu  # noqa: F401
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("torch_ssgi.wgpu needs the wgpu package: pip install 'torch-ssgi[wgpu]'") from exc

from ._device import NO_ADAPTER_HELP, get_device, has_adapter
from ._shaders import load_source, shader_dir
from .bilateral import BilateralBlur
from .reproject import ReprojectingTemporalAccumulation
from .temporal import TemporalAccumulation
from .tensor_blur import TensorBilateralBlur, bilateral_blur
from .tensor_reproject import TensorReprojectingTemporalAccumulation
from .tensor_temporal import TensorTemporalAccumulation

__all__ = [
    "NO_ADAPTER_HELP",
    "BilateralBlur",
    "ReprojectingTemporalAccumulation",
    "TemporalAccumulation",
    "TensorBilateralBlur",
    "TensorReprojectingTemporalAccumulation",
    "TensorTemporalAccumulation",
    "bilateral_blur",
    "get_device",
    "has_adapter",
    "load_source",
    "shader_dir",
]
