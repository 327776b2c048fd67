"""torch_ssgi: edge-aware bilateral blur and temporal accumulation for noisy SSGI, with WGSL twins.

``import torch_ssgi`` never imports wgpu; the GPU-shader path lives in ``torch_ssgi.wgpu``.
"""

from ._version import __version__
from .atrous import ATrousFilter, atrous_filter
from .bilateral import STRATEGIES, BilateralBlur, bilateral_blur, gaussian_weights
from .firefly import FireflyClamp, firefly_clamp
from .pipeline import SSGIDenoiser
from .sequence import DenoiseSettings, denoise_sequence
from .temporal import TemporalAccumulation, temporal_blend
from .variance import SpatialVariance, luminance, spatial_variance

__all__ = [
    "__version__",
    "STRATEGIES",
    "ATrousFilter",
    "BilateralBlur",
    "DenoiseSettings",
    "FireflyClamp",
    "SpatialVariance",
    "SSGIDenoiser",
    "TemporalAccumulation",
    "atrous_filter",
    "bilateral_blur",
    "denoise_sequence",
    "firefly_clamp",
    "luminance",
    "spatial_variance",
    "gaussian_weights",
    "temporal_blend",
]
