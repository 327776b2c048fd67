"""Native CPU kernels: C++ sources shipped with the package, compiled for the host CPU at first use.

``build.load_kernel`` compiles a source beside this file with the host C++ compiler and loads it with
``ctypes`` (no torch headers, so a build takes a second or two); ``bilateral_op`` wraps the bilateral blur
kernel as a ``torch.library`` custom operator with autograd (``strategy="native"`` of
:func:`torch_ssgi.bilateral_blur`).
"""
