"""The blur settings: a :class:`BlurCase` per kernel, strategy, dtype, backend, passes; their timed runs."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import torch
from torch import Tensor

from ..bilateral import bilateral_blur, blur_path
from .inputs import gbuffer, peer_guides, ximgproc
from .measure import errors, finish_row, timed_row
from .options import DTYPES, SIGMA_DEPTH, SIGMA_NORMAL, SIGMA_SPATIAL, StudyOptions


def blur_ops_per_pixel(k: int, channels: int = 3) -> int:
    """Arithmetic operations per output pixel of the formula, counted at the minimum an implementation needs:
    each symmetric pair weight once (|dd|, scale, exp, 3-term dot, max, 4 squarings for ^16, 2 products,
    spatial factor: 17), every tap accumulated (C multiply-adds + the weight sum: 2C + 1), one divide per
    channel. ``exp`` counts as one operation, so the floor is optimistic (a true lower bound)."""
    return 17 * (k * k - 1) // 2 + (2 * channels + 1) * k * k + channels + 1


#: Strategies whose first call in a process compiles a graph or builds (or loads) a kernel, and whose rows
#: repeat the quality of the fused row of the same formula.
BUILT_STRATEGIES = ("auto", "compiled", "native")


@dataclass
class BlurCase:
    """One blur setting: how to prepare its inputs, call it, and its float64 reference."""

    name: str
    group: str  # kernel | strategy | dtype | backend | passes | peer
    kernel: int = 5
    strategy: str = "fused"
    dtype: str = "float32"
    backend: str = "torch"  # torch | wgpu | kornia | opencv
    passes: int = 1
    extra: dict = field(default_factory=dict)

    @property
    def compiled(self) -> bool:
        return self.backend == "torch" and self.strategy == "compiled"

    @property
    def builds(self) -> bool:
        """Its first call in a process compiles a graph or builds (or loads) the native kernel."""
        return self.backend == "torch" and self.strategy in BUILT_STRATEGIES

    def bytes_per_pixel(self, C: int = 3) -> int:
        item = torch.finfo(DTYPES.get(self.dtype, torch.float32)).bits // 8
        if self.backend == "opencv":
            per_pass = (C + 1 + C) * 4  # radiance, depth guide, output
        elif self.backend == "kornia":
            per_pass = (C + 4 + C) * item
        else:
            per_pass = (C + 1 + 3 + C) * item  # radiance, depth, normal in; radiance out
            if self.backend == "atrous" and self.extra.get("luminance") is not None:
                per_pass += 2 * 4  # float32 variance in and out
        return per_pass * self.passes

    def ops_per_pixel(self, C: int = 3) -> int:
        k = self.kernel
        if self.backend == "kornia":  # per tap: 4-channel L1 distance (11), 2 exps, 2 products, C+1 FMAs
            return (11 + 4 + 2 * (C + 1)) * k * k + C
        if self.backend == "opencv":  # per tap: 1-channel distance, table lookup exp, product, C+1 FMAs
            return (5 + 2 * (C + 1)) * k * k + C
        if self.backend == "atrous":
            if self.extra.get("luminance") is None:  # the seed's weight: the blur's count per pass
                return blur_ops_per_pixel(k, C) * self.passes
            # Per symmetric pair once: |dd|, 3-term dot, max, 4 squarings, spatial factor, |dl| (15); per
            # tap: dd + dl * inv, exp, times the pair part (3) and the variance propagation (w^2 var: 3).
            taps = k * k - 1
            return (15 * (taps // 2) + 6 * taps + (2 * C + 1) * k * k + C + 1) * self.passes
        return blur_ops_per_pixel(k, C) * self.passes

    def prepare(self, x: Tensor, d: Tensor, n: Tensor):
        if self.backend == "opencv":
            dd, _ = peer_guides(d, n)
            return (
                x[0].permute(1, 2, 0).contiguous().numpy(),
                dd[0, 0].contiguous().numpy(),
            )
        if self.backend == "kornia":
            dd, nn_ = peer_guides(d, n)
            dt = DTYPES[self.dtype]
            return x.to(dt), torch.cat([dd, nn_], dim=1).to(dt)
        dt = DTYPES[self.dtype]
        return x.to(dt), d.to(dt), n.to(dt)

    def call(self, prepared, runner=None):
        if self.backend == "opencv":
            cv2 = ximgproc()
            src, joint = prepared
            out = src
            for _ in range(self.passes):
                out = cv2.ximgproc.jointBilateralFilter(
                    joint, out, self.kernel, SIGMA_DEPTH, SIGMA_SPATIAL, borderType=cv2.BORDER_REPLICATE
                )
            return out
        if self.backend == "kornia":
            import kornia

            x, guide = prepared
            for _ in range(self.passes):
                x = kornia.filters.joint_bilateral_blur(
                    x,
                    guide,
                    self.kernel,
                    SIGMA_DEPTH,
                    (SIGMA_SPATIAL, SIGMA_SPATIAL),
                    border_type="replicate",
                )
            return x
        x, d, n = prepared
        if self.backend == "atrous":
            from ..atrous import atrous_filter

            return atrous_filter(
                x,
                d,
                n,
                passes=self.passes,
                kernel_size=self.kernel,
                sigma_spatial=SIGMA_SPATIAL,
                sigma_depth=SIGMA_DEPTH,
                sigma_normal=SIGMA_NORMAL,
                sigma_luminance=self.extra.get("luminance"),
            )
        for _ in range(self.passes):
            if self.backend == "wgpu":
                x = runner(
                    x,
                    d,
                    n,
                    kernel_size=self.kernel,
                    sigma_spatial=SIGMA_SPATIAL,
                    sigma_depth=SIGMA_DEPTH,
                    sigma_normal=SIGMA_NORMAL,
                )
            else:
                x = bilateral_blur(
                    x,
                    d,
                    n,
                    kernel_size=self.kernel,
                    sigma_spatial=SIGMA_SPATIAL,
                    sigma_depth=SIGMA_DEPTH,
                    sigma_normal=SIGMA_NORMAL,
                    strategy=self.strategy,
                )
        return x

    def to_tensor(self, out) -> Tensor:
        if self.backend == "opencv":
            return torch.from_numpy(out).permute(2, 0, 1)[None].to(torch.float64)
        return out.to(torch.float64)

    def reference(self, x: Tensor, d: Tensor, n: Tensor) -> Tensor | None:
        """float64 run of this setting's exact formula on the same (float32) inputs; None for OpenCV,
        which has no float64 path (kornia's reference is kornia's own formula in float64)."""
        if self.backend == "opencv":
            return None
        own = self.backend in ("kornia", "atrous")
        ref = dataclasses.replace(
            self, dtype="float32", backend=self.backend if own else "torch", strategy="fused"
        )
        prepared = tuple(t.to(torch.float64) for t in ref.prepare(x, d, n))
        return ref.call(prepared).to(torch.float64)


def blur_cases(
    opts: StudyOptions, have_wgpu: bool, have_cv2: bool, have_atrous: bool = True
) -> list[BlurCase]:
    cases: list[BlurCase] = []
    for k in opts.kernels:
        for s in opts.strategies:
            if s == "compiled" and k not in opts.compiled_kernels:
                continue
            cases.append(
                BlurCase(f"{s} k{k}", "kernel" if s == "fused" else "strategy", kernel=k, strategy=s)
            )
    for dt in opts.dtypes:
        for s in opts.dtype_strategies:
            if s in opts.strategies:
                cases.append(BlurCase(f"{s} k5 {dt}", "dtype", kernel=5, strategy=s, dtype=dt))
    for k, p in opts.passes:
        cases.append(BlurCase(f"fused k{k} x{p} passes", "passes", kernel=k, passes=p))
    if have_atrous:
        for k, p, lum in opts.atrous:
            name = f"atrous k{k} steps {','.join(str(2**i) for i in range(p))}" + (" svgf" if lum else "")
            cases.append(
                BlurCase(name, "atrous", kernel=k, backend="atrous", passes=p, extra={"luminance": lum})
            )
    if have_wgpu:
        for k in opts.wgpu_kernels:
            cases.append(BlurCase(f"wgpu k{k}", "backend", kernel=k, backend="wgpu"))
    for k in opts.peer_kernels:
        cases.append(BlurCase(f"kornia joint_bilateral k{k}", "peer", kernel=k, backend="kornia"))
        if have_cv2:
            cases.append(BlurCase(f"opencv jointBilateral k{k}", "peer", kernel=k, backend="opencv"))
    return cases


def run_blur(opts: StudyOptions, cases: list[BlurCase], floors: dict, runner) -> list[dict]:
    rows = []
    for H, W in opts.sizes:
        x, d, n = gbuffer(H, W)
        refs: dict = {}
        for case in cases:
            prepared = case.prepare(x, d, n)
            with torch.inference_mode():

                def fn(case=case, prepared=prepared):
                    return case.call(prepared, runner)

                row = timed_row(fn, opts, H, W, case.builds, memory=not case.compiled)
                if case.backend == "torch":  # the path it ran ("auto" resolved)
                    row["path"] = blur_path(case.strategy, *prepared)
                out = case.to_tensor(fn())
                own = case.backend if case.backend in ("kornia", "atrous") else "torch"
                key = (case.kernel, case.passes, own, case.extra.get("luminance"))
                if key not in refs:
                    refs[key] = case.reference(x, d, n)
                ref = refs[key] if case.backend != "opencv" else None
                row["max_abs_err"], row["rel_l2_err"] = errors(out, ref)
            fields = dict(group=case.group, kernel=case.kernel, strategy=case.strategy, dtype=case.dtype)
            fields.update(backend=case.backend, passes=case.passes)
            rows.append(finish_row(row, "blur", case, H, W, floors, **fields))
    return rows
