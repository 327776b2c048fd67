"""Importing Mitsuba 3 with a variant this machine can run.

drjit's LLVM back end (variants ``llvm_*``) JIT-compiles through a system ``libLLVM``; drjit 1.5 aborts with
LLVM 14/15 ("LLVM ERROR: Cannot select ... fminimum") and works with LLVM 19. So, before drjit is first
imported, an unset ``DRJIT_LIBLLVM_PATH`` is pointed at a libLLVM 19 found in the usual Debian/Ubuntu
places; with one (or with ``DRJIT_LIBLLVM_PATH`` already set by the user) the variant is ``llvm_ad_rgb``,
else ``scalar_rgb`` (no LLVM needed, about 2x slower). ``TORCH_SSGI_MITSUBA_VARIANT`` overrides the choice.
"""

from __future__ import annotations

import glob
import os
import sys
from types import ModuleType

__all__ = [
    "INSTALL_HELP",
    "LLVM_ENV",
    "VARIANT_ENV",
    "RendererUnavailable",
    "find_libllvm19",
    "load_mitsuba",
    "versions",
]

LLVM_ENV = "DRJIT_LIBLLVM_PATH"
VARIANT_ENV = "TORCH_SSGI_MITSUBA_VARIANT"
INSTALL_HELP = (
    "the Mitsuba renderer needs the 'render' extra: pip install 'torch-ssgi[render]' (mitsuba, drjit); "
    "for its fast LLVM variant also install libLLVM 19 (Debian/Ubuntu: apt-get install libllvm19)"
)
#: Where Debian and Ubuntu put libLLVM 19 (multiarch folders first), in the order searched.
LLVM_PATTERNS = (
    "/usr/lib/*-linux-gnu/libLLVM.so.19*",
    "/usr/lib/*-linux-gnu/libLLVM-19.so*",
    "/usr/lib/llvm-19/lib/libLLVM.so.19*",
    "/usr/lib/llvm-19/lib/libLLVM-19.so*",
    "/usr/lib/llvm-19/lib/libLLVM.so",
    "/usr/local/lib/libLLVM.so.19*",
)
_VARIANTS = ("llvm_ad_rgb", "scalar_rgb")


class RendererUnavailable(ImportError):
    """Mitsuba 3 (the ``render`` extra) is not installed, or its variant cannot be set; says how to fix it."""


def find_libllvm19() -> str | None:
    """The first libLLVM 19 shared library found in :data:`LLVM_PATTERNS`, or None.

    Example:
        >>> path = find_libllvm19()
        >>> path is None or "LLVM" in path
        True
    """
    for pattern in LLVM_PATTERNS:
        for path in sorted(glob.glob(pattern)):
            if os.path.isfile(path):
                return path
    return None


def _choose_variant() -> str:
    wanted = os.environ.get(VARIANT_ENV)
    if wanted:
        if wanted not in _VARIANTS:
            raise RendererUnavailable(
                f"{VARIANT_ENV}: expected one of {', '.join(_VARIANTS)}, got {wanted!r}"
            )
        return wanted
    if os.environ.get(LLVM_ENV):
        return "llvm_ad_rgb"
    if "drjit" in sys.modules:  # too late to point drjit at an LLVM: only the scalar variant is safe
        return "scalar_rgb"
    path = find_libllvm19()
    if path is None:
        return "scalar_rgb"
    os.environ[LLVM_ENV] = path
    return "llvm_ad_rgb"


_loaded: tuple[ModuleType, str] | None = None


def load_mitsuba() -> tuple[ModuleType, str]:
    """``(mitsuba, variant)``: imports Mitsuba once, with the variant chosen as the module docstring says.

    Raises:
        RendererUnavailable: mitsuba/drjit are not installed, or the variant is not available.
    """
    global _loaded
    if _loaded is not None:
        return _loaded
    variant = _choose_variant()
    try:
        import mitsuba as mi
    except ImportError as err:
        raise RendererUnavailable(f"{INSTALL_HELP} ({err})") from None
    current = mi.variant()
    if current is not None and current != variant:
        variant = current  # someone set it first (e.g. an application): respect it if it is an RGB one
        if not variant.endswith("_rgb"):
            raise RendererUnavailable(
                f"mitsuba variant {variant!r} is set by another caller; torch_ssgi renders need an RGB "
                f"variant ({', '.join(_VARIANTS)})"
            )
    else:
        try:
            mi.set_variant(variant)
        except (ImportError, AttributeError, ValueError) as err:
            raise RendererUnavailable(f"mitsuba variant {variant!r} is not available: {err}") from None
    _loaded = (mi, variant)
    return _loaded


def versions() -> dict[str, str]:
    """Versions that change a render: mitsuba, drjit and the variant (part of every cache key)."""
    mi, variant = load_mitsuba()
    import drjit as dr

    return {"mitsuba": mi.__version__, "drjit": dr.__version__, "variant": variant}
