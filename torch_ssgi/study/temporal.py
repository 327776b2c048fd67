"""The temporal settings: a :class:`TemporalCase` per mode, blend, dtype and backend; their timed runs."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch

from ..temporal import TemporalAccumulation
from .inputs import temporal_inputs
from .measure import errors, finish_row, timed_row
from .options import DTYPES, TEMPORAL_MODES, StudyOptions


@dataclass
class TemporalCase:
    name: str
    mode: str
    blend: float = 0.1
    dtype: str = "float32"
    backend: str = "torch"  # torch | wgpu

    def module(self, device=None):
        cfg = TEMPORAL_MODES[self.mode]
        if self.backend == "wgpu":
            import torch_ssgi.wgpu as tw

            if cfg is None:
                return tw.TensorTemporalAccumulation(self.blend, device=device)
            return tw.TensorReprojectingTemporalAccumulation(self.blend, device=device, **cfg)
        return TemporalAccumulation(self.blend, **(cfg or {}))

    def step(self, module, x, d, n, motion):
        if TEMPORAL_MODES[self.mode] is None:
            return module(x)
        return module(x, motion=motion, depth=d, normal=n)

    def bytes_per_pixel(self, C: int = 3) -> int:
        item = torch.finfo(DTYPES[self.dtype]).bits // 8
        hist = 4  # float32 history for every input dtype
        if TEMPORAL_MODES[self.mode] is None:
            return C * item * 2 + C * hist  # current in, output out; history in
        cfg = TEMPORAL_MODES[self.mode]
        cur = (C + 2 + 1 + 3) * item  # current, motion, depth, normal
        prev = C * hist + (1 + 3) * 4  # history, previous depth and normals
        length = 8 if cfg["history_length"] else 0  # read + write the history length
        return cur + prev + length + C * item

    def ops_per_pixel(self, C: int = 3) -> int:
        cfg = TEMPORAL_MODES[self.mode]
        if cfg is None:
            return 3 * C  # finite test + lerp (2) per channel
        # bilinear fetch: 4 taps x (relative depth test 4, normal dot + test 6, weight 2, C + 1 FMAs),
        # + coordinates 6
        ops = 4 * (4 + 6 + 2 + 2 * (C + 2)) + 6 + 4 + 3 * C
        if cfg["history_length"]:
            ops += 4
        if cfg["clamp"]:  # YCoCg in/out (3 x 5 each), 3x3 sums of x and x^2, mean/std, clip
            ops += 30 + 9 * C * 3 + 5 * C + 2 * C
        return ops


def temporal_cases(opts: StudyOptions, have_wgpu: bool) -> list[TemporalCase]:
    cases = []
    for mode in opts.temporal_modes:
        for blend in opts.blends:
            cases.append(TemporalCase(f"{mode} b{blend:g}", mode, blend))
    if "+ clamping" in opts.temporal_modes:
        for dt in opts.temporal_dtypes:
            cases.append(TemporalCase(f"+ clamping b0.1 {dt}", "+ clamping", 0.1, dt))
    if have_wgpu:
        for mode in opts.temporal_modes:
            cases.append(TemporalCase(f"wgpu {mode} b0.1", mode, 0.1, backend="wgpu"))
    return cases


def run_temporal(opts: StudyOptions, cases: list[TemporalCase], floors: dict, wgpu_device) -> list[dict]:
    rows = []
    for H, W in opts.sizes:
        xs, d, n, motion = temporal_inputs(H, W, max(2, opts.temporal_frames))
        refs: dict = {}
        for case in cases:
            dt = DTYPES[case.dtype]
            xd, dd, nd, md = (t.to(dt) for t in (xs[0], d, n, motion))
            with torch.inference_mode():
                module = case.module(wgpu_device)
                case.step(module, xd, dd, nd, md)  # seeds the history: timing is of steady-state frames
                row = timed_row(lambda m=module, c=case, a=(xd, dd, nd, md): c.step(m, *a), opts, H, W, False)
                # error: the same frame sequence in this setting vs a float64 torch module
                key = (case.mode, case.blend)
                if key not in refs:
                    ref_case = dataclasses.replace(case, dtype="float32", backend="torch")
                    ref_mod = ref_case.module()
                    for x in xs:
                        ref = ref_case.step(ref_mod, *(t.double() for t in (x, d, n, motion)))
                    refs[key] = ref
                module = case.module(wgpu_device)
                for x in xs:
                    out = case.step(module, x.to(dt), dd, nd, md)
                row["max_abs_err"], row["rel_l2_err"] = errors(out.double(), refs[key])
            fields = dict(group="temporal", mode=case.mode, blend=case.blend, dtype=case.dtype)
            rows.append(finish_row(row, "temporal", case, H, W, floors, backend=case.backend, **fields))
    return rows
