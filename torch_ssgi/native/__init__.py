"""Native CPU kernels: C++ sources shipped with the package, compiled for the host CPU at first use.

One source per operation (``bilateral_blur.cpp``, ``atrous.cpp``) over the shared machinery of ``common.h``
(vector type, exp, sanitising, row rings, thread bands). ``build.load_kernel`` compiles a source with the
host C++ compiler and loads it with ``ctypes`` (no torch headers, so a build takes a few seconds, cached);
``ops`` registers the kernels as ``torch.library`` custom operators with autograd through the torch paths
(``strategy="native"`` of :func:`torch_ssgi.bilateral_blur` and :func:`torch_ssgi.atrous_filter`).
"""
