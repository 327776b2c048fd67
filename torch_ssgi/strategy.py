"""Which implementation runs a call: the one place that decides ``strategy="auto"`` and reaches native code.

Every op with a C++ kernel (the bilateral blur, the temporal modes, the a-trous filter) takes
``strategy="auto"`` by default, and :func:`resolve` turns it into a concrete path on every call:

=====================================================  ===================================================
the call                                               path
=====================================================  ===================================================
CPU tensors, no gradient needed, the kernel loads      ``"native"`` (the C++ kernel)
a gradient is needed (grad mode on and an input        the op's torch path (the native ops differentiate
requires grad)                                         through it anyway; this skips a recompute)
CUDA (any non-CPU device)                              the op's torch path
no C++ compiler, or the build failed                   the op's torch path, with one warning per process
                                                       saying why and how to get the native path
=====================================================  ===================================================

"The kernel loads" means it was built before (the build cache of :mod:`torch_ssgi.native.build`, or
earlier in this process) or a C++ compiler builds it now: the first native call of a process with an
empty cache compiles the kernel once (a few seconds) and caches it for every later process. An explicit
strategy (``"native"``, ``"fused"``, ...) is never second-guessed.

Dependencies point one way: the torch ops import this module, this module imports the native package
only inside :func:`native_op` and :func:`native_ready` (so ``import torch_ssgi`` compiles nothing), and the
native ops (``torch_ssgi.native.ops``) import the torch ops for their backward.
"""

from __future__ import annotations

import threading
import warnings
from collections.abc import Callable

import torch
from torch import Tensor

__all__ = ["AUTO", "NATIVE", "resolve", "wants_native", "native_ready", "native_op", "NativeFallbackWarning"]

AUTO = "auto"
NATIVE = "native"

_lock = threading.Lock()
#: kernel source name -> None (loads) or the reason it does not (the build error).
_ready: dict[str, str | None] = {}
_warned = False
_UNKNOWN = "not tried yet"


class NativeFallbackWarning(RuntimeWarning):
    """``strategy="auto"`` runs the torch path because the native kernel cannot be built or loaded."""


def _load(kernel: str) -> None:
    from .native.build import load_kernel

    load_kernel(kernel)


@torch.compiler.disable
def native_ready(kernel: str) -> bool:
    """Whether the C++ kernel ``kernel`` (a source of ``torch_ssgi/native``) loads, building it if needed.

    The answer is kept for the process. The first ``False`` of a process warns once
    (:class:`NativeFallbackWarning`) with the reason and how to get the native path.
    """
    global _warned
    with _lock:
        if kernel not in _ready:
            from .native.build import NativeBuildError

            try:
                _load(kernel)
                _ready[kernel] = None
            except NativeBuildError as e:
                _ready[kernel] = str(e)
        reason = _ready[kernel]
        if reason is None:
            return True
        if not _warned:
            _warned = True
            warnings.warn(
                f"strategy='auto' runs the torch path on the CPU because the native kernel is unavailable "
                f"({reason.splitlines()[0]}). For the native path (several times faster for inference) "
                "install a C++ compiler (e.g. `apt-get install g++`, or set CXX) and restart; pass an "
                "explicit strategy to silence this.",
                NativeFallbackWarning,
                stacklevel=3,
            )
        return False


def wants_native(*tensors: Tensor | None) -> bool:
    """Whether ``"auto"`` may take the native path for these inputs, the kernel aside: all on the CPU and no
    gradient needed (grad mode off, or no input requires grad). ``None`` entries are skipped."""
    present = [t for t in tensors if t is not None]
    if any(t.device.type != "cpu" for t in present):
        return False
    return not (torch.is_grad_enabled() and any(t.requires_grad for t in present))


def resolve(strategy: str, torch_path: str, kernel: str | None, *tensors: Tensor | None) -> str:
    """The path one call takes: ``strategy`` itself unless it is ``"auto"`` (see the module docstring).

    Args:
        strategy: the op's ``strategy=`` argument, already checked against its choices.
        torch_path: what ``"auto"`` runs where native does not (e.g. ``"fused"`` for the blur).
        kernel: the C++ source of the op's native kernel, e.g. ``"bilateral_blur.cpp"`` (None: the op has
            none yet, ``"auto"`` is its torch path).
        *tensors: the call's tensor inputs (device and ``requires_grad`` decide; None skipped).

    Returns:
        ``"native"``, ``torch_path``, or ``strategy`` when it is not ``"auto"``.

    Example:
        >>> import torch
        >>> x = torch.rand(1, 3, 4, 4, requires_grad=True)
        >>> resolve("auto", "fused", "bilateral_blur.cpp", x)  # a gradient flows: the torch path
        'fused'
        >>> resolve("fused", "fused", "bilateral_blur.cpp", x.detach())
        'fused'
    """
    if strategy != AUTO:
        return strategy
    if kernel is None or not wants_native(*tensors):
        return torch_path
    # A kernel known to load is a dict lookup that torch.compile traces (native_ready is a graph break).
    if _ready.get(kernel, _UNKNOWN) is None or native_ready(kernel):
        return NATIVE
    return torch_path


def native_op(name: str) -> Callable:
    """The native operator ``name`` of :mod:`torch_ssgi.native.ops` (imported on first use).

    Example:
        >>> callable(native_op("bilateral_blur_native"))
        True
    """
    # A plain import statement, not importlib: torch.compile traces it (importlib.import_module is skipped,
    # a graph break that fullgraph=True refuses).
    from .native import ops

    return getattr(ops, name)
