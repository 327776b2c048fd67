"""Getting a wgpu device, with an error that says how to install a software adapter when none exists."""

from __future__ import annotations

import wgpu

__all__ = ["NO_ADAPTER_HELP", "get_device", "has_adapter"]

NO_ADAPTER_HELP = (
    "no wgpu adapter found. Install a GPU driver, or a software Vulkan adapter (Mesa lavapipe): "
    "`apt-get install mesa-vulkan-drivers`"
)

POWER_PREFERENCES = ("high-performance", "low-power")
#: Requested when the adapter has them; the benchmark uses timestamp queries.
OPTIONAL_FEATURES = ("timestamp-query",)

_devices: dict[str, wgpu.GPUDevice] = {}


def _request_adapter(power_preference: str) -> wgpu.GPUAdapter | None:
    try:
        return wgpu.gpu.request_adapter_sync(power_preference=power_preference)
    except Exception:  # wgpu-native raises when no backend has an adapter
        return None


def has_adapter(power_preference: str = "high-performance") -> bool:
    """True when a wgpu adapter (hardware or software) exists on this machine."""
    return power_preference in _devices or _request_adapter(power_preference) is not None


def get_device(power_preference: str = "high-performance") -> wgpu.GPUDevice:
    """The shared wgpu device for ``power_preference``, created on first use.

    Features from ``OPTIONAL_FEATURES`` (``timestamp-query``) are enabled when the adapter offers them.

    Args:
        power_preference: ``"high-performance"`` (default) or ``"low-power"``.

    Returns:
        A ``wgpu.GPUDevice``; the same object on every call with the same preference.

    Raises:
        ValueError: unknown ``power_preference``.
        RuntimeError: no adapter exists; the message says how to install a software one.

    Example:
        >>> device = get_device()
        >>> device is get_device()
        True
    """
    if power_preference not in POWER_PREFERENCES:
        raise ValueError(f"power_preference: expected one of {POWER_PREFERENCES}, got {power_preference!r}")
    device = _devices.get(power_preference)
    if device is None:
        adapter = _request_adapter(power_preference)
        if adapter is None:
            raise RuntimeError(NO_ADAPTER_HELP)
        features = [f for f in OPTIONAL_FEATURES if f in adapter.features]
        device = adapter.request_device_sync(label="torch_ssgi", required_features=features)
        _devices[power_preference] = device
    return device
