"""torch_ssgi: edge-aware bilateral blur and temporal accumulation for noisy SSGI, with WGSL twins.

``import torch_ssgi`` never imports wgpu; the GPU-shader path lives in ``torch_ssgi.wgpu``.
"""

from ._version import __version__
from .bilateral import STRATEGIES, BilateralBlur, bilateral_blur, gaussian_weights
from .pipeline import SSGIDenoiser
from .temporal import TemporalAccumulation, temporal_blend

__all__ = [
    "__version__",
    "STRATEGIES",
    "BilateralBlur",
    "SSGIDenoiser",
    "TemporalAccumulation",
    "bilateral_blur",
    "gaussian_weights",
    "temporal_blend",
]
