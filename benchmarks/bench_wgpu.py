"""wgpu passes vs the torch path, at 512x512 and 1920x1080: dispatch, upload, readback, full calls.

Run: ``XDG_RUNTIME_DIR=$(mktemp -d) python benchmarks/bench_wgpu.py [--runs 7] [--out PATH]``.
Writes ``benchmarks/results/wgpu_<adapter>.md`` (``wgpu_lavapipe.md`` on Mesa's software Vulkan).

* dispatch: GPU time of one compute pass from timestamp queries (nanoseconds, when the adapter has the
  ``timestamp-query`` feature), else the wall time of submit + wait.
* upload: pack the tensors into RGBA straight into a mapped staging buffer + the queue's
  ``copy_buffer_to_texture`` (submit, then wait).
* readback: ``copy_texture_to_buffer`` + map + strip the 256-byte row padding + back to a tensor.
* full call: tensor in, tensor out (``TensorBilateralBlur`` / ``TensorTemporalAccumulation``).
* torch: ``torch_ssgi.bilateral_blur(strategy="fused")`` and ``torch_ssgi.TemporalAccumulation`` on
  the CPU, in the same run.
* a-trous: ``TensorATrousFilter`` full calls with the quality preset's settings (4 passes of 3x3,
  ``sigma_luminance=6``, ``sigma_depth=0.03``, a given variance), without and with its two options
  (``depth_step_power=2``, ``prefilter_luminance=True``: one more dispatch, the luminance guide), timed
  round-robin in one loop so that their ratio is paired; then torch ``atrous_filter(strategy="fused")``
  with the options.

Every number is the median of ``--runs`` (>= 5) runs after one warm-up run.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import torch
import wgpu
from _common import cpu_name, write_result

import torch_ssgi
import torch_ssgi.wgpu as tw

SIZES = ((512, 512), (1920, 1080))
TARGET_DISPATCH_MS = 250.0  # blur at 1920x1080 on lavapipe
TARGET_TRANSFER_SHARE = 0.15  # upload + pack + readback / full tensor-to-tensor call


class Timing(float):
    """A median in ms that also carries the fastest run (``.min``): on a shared machine the minimum shows
    the uncontended cost, the median what a run typically got."""

    def __new__(cls, times):
        obj = super().__new__(cls, statistics.median(times))
        obj.min = min(times)
        return obj

    def __format__(self, spec):
        return f"{float(self):{spec}} ({self.min:{spec}})"


def median_ms(fn, runs: int) -> Timing:
    fn()  # warm-up
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return Timing(times)


class PassTimer:
    """GPU time of one compute pass: timestamp queries when available, else wall time of submit + wait."""

    def __init__(self, device: wgpu.GPUDevice) -> None:
        self.device = device
        self.timestamps = "timestamp-query" in device.features
        self.wait_buffer = device.create_buffer(
            size=16, usage=wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ
        )
        if self.timestamps:
            self.query_set = device.create_query_set(type="timestamp", count=2)
            self.resolve = device.create_buffer(
                size=16, usage=wgpu.BufferUsage.QUERY_RESOLVE | wgpu.BufferUsage.COPY_SRC
            )

    def wait(self, encoder=None) -> None:
        """Submits ``encoder`` (or an empty one) and waits: mapping a buffer that this submit writes is
        the wait (``on_submitted_work_done_sync`` raised TypeError here)."""
        encoder = encoder or self.device.create_command_encoder()
        encoder.clear_buffer(self.wait_buffer)
        self.device.queue.submit([encoder.finish()])
        self.wait_buffer.map_sync(wgpu.MapMode.READ)
        self.wait_buffer.unmap()

    def time_ms(self, record) -> float:
        """Runs ``record(encoder, timestamp_writes)`` once; returns the pass's milliseconds."""
        encoder = self.device.create_command_encoder()
        if not self.timestamps:
            t0 = time.perf_counter()
            record(encoder, None)
            self.wait(encoder)
            return (time.perf_counter() - t0) * 1e3
        writes = {
            "query_set": self.query_set,
            "beginning_of_pass_write_index": 0,
            "end_of_pass_write_index": 1,
        }
        record(encoder, writes)
        encoder.resolve_query_set(self.query_set, 0, 2, self.resolve, 0)
        encoder.copy_buffer_to_buffer(self.resolve, 0, self.wait_buffer, 0, 16)
        self.device.queue.submit([encoder.finish()])
        self.wait_buffer.map_sync(wgpu.MapMode.READ)
        t = np.frombuffer(self.wait_buffer.read_mapped(), dtype=np.uint64)
        self.wait_buffer.unmap()
        return float(t[1] - t[0]) / 1e6  # nanoseconds -> ms

    def median_ms(self, record, runs: int) -> Timing:
        self.time_ms(record)
        return Timing([self.time_ms(record) for _ in range(runs)])


def gbuffer(W: int, H: int):
    g = torch.Generator().manual_seed(0)
    x = torch.rand(1, 3, H, W, generator=g)
    d = (
        1.0
        + 0.5 * (torch.arange(W) >= W // 2).float().expand(1, 1, H, W)
        + 0.02 * torch.rand(1, 1, H, W, generator=g)
    )
    n = torch.nn.functional.normalize(
        torch.randn(1, 3, H, W, generator=g) * 0.1 + torch.tensor([0, 0, 1.0]).view(1, 3, 1, 1), dim=1
    )
    return x, d, n


def bench_blur(device, timer: PassTimer, W: int, H: int, runs: int) -> dict:
    x, d, n = gbuffer(W, H)
    runner = tw.TensorBilateralBlur(device)
    runner(x, d, n)  # builds textures and pipeline
    frames, guides = runner._resources(x)
    (_, in_view), (_, out_view) = frames.inputs[0], frames.outputs[0]

    def record(encoder, writes):
        runner.blur.dispatch(
            encoder, in_view, guides.depth[0][1], guides.normal[0][1], out_view, W, H, timestamp_writes=writes
        )

    def upload():
        frames.upload(x)
        guides.upload(device.queue, d, n)
        timer.wait()

    def readback():
        encoder = device.create_command_encoder()
        frames.read_outputs(encoder)
        device.queue.submit([encoder.finish()])
        frames.result(3, torch.float32)

    return {
        "dispatch": timer.median_ms(record, runs),
        "upload": median_ms(upload, runs),
        "readback": median_ms(readback, runs),
        "full": median_ms(lambda: runner(x, d, n), runs),
        "torch": median_ms(lambda: torch_ssgi.bilateral_blur(x, d, n, strategy="fused"), runs),
    }


def bench_temporal(device, timer: PassTimer, W: int, H: int, runs: int) -> dict:
    x = torch.rand(1, 3, H, W)
    module = tw.TensorTemporalAccumulation(0.1, device=device)
    module(x)
    module(x)
    frames, temporal = module._frames, module._passes[0]
    (_, in_view), (_, out_view) = frames.inputs[0], frames.outputs[0]

    def record(encoder, writes):
        temporal.dispatch(encoder, in_view, out_view, W, H, timestamp_writes=writes)

    def upload():
        frames.upload(x)
        timer.wait()

    def readback():
        encoder = device.create_command_encoder()
        frames.read_outputs(encoder)
        device.queue.submit([encoder.finish()])
        frames.result(3, torch.float32)

    ref = torch_ssgi.TemporalAccumulation(0.1)
    ref(x)
    return {
        "dispatch": timer.median_ms(record, runs),
        "upload": median_ms(upload, runs),
        "readback": median_ms(readback, runs),
        "full": median_ms(lambda: module(x), runs),
        "torch": median_ms(lambda: ref(x), runs),
    }


ATROUS_QUALITY = dict(passes=4, kernel_size=3, sigma_luminance=6.0, sigma_depth=0.03)
ATROUS_OPTIONS = dict(depth_step_power=2.0, prefilter_luminance=True)


def bench_atrous(device, W: int, H: int, runs: int) -> dict:
    """Full calls of the a-trous twin without / with the options and the torch path, round-robin."""
    from torch_ssgi.wgpu.atrous import TensorATrousFilter

    x, d, n = gbuffer(W, H)
    var = 0.05 * torch.rand(1, 1, H, W, generator=torch.Generator().manual_seed(1))
    runner = TensorATrousFilter(device)
    calls = {
        "plain": lambda: runner(x, d, n, var, **ATROUS_QUALITY),
        "options": lambda: runner(x, d, n, var, **ATROUS_QUALITY, **ATROUS_OPTIONS),
    }
    times: dict[str, list[float]] = {k: [] for k in calls}
    for fn in calls.values():
        fn()  # warm-up
    for _ in range(runs):
        for k, fn in calls.items():
            t0 = time.perf_counter()
            fn()
            times[k].append((time.perf_counter() - t0) * 1e3)
    ratio = statistics.median(b / a for a, b in zip(times["plain"], times["options"], strict=True))
    # torch after them, timed like the other passes' torch columns (its threads and lavapipe's share the CPU).
    torch_ms = median_ms(
        lambda: torch_ssgi.atrous_filter(x, d, n, var, strategy="fused", **ATROUS_QUALITY, **ATROUS_OPTIONS),
        runs,
    )
    return {**{k: Timing(v) for k, v in times.items()}, "ratio": ratio, "torch": torch_ms}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7, help="timed runs per number (>= 5), after one warm-up")
    parser.add_argument("--out", type=Path, default=None, help="results file (default: by adapter)")
    args = parser.parse_args()
    if args.runs < 5:
        parser.error(f"--runs: expected >= 5, got {args.runs}")
    device = tw.get_device()
    info = device.adapter_info
    timer = PassTimer(device)
    rows = []
    for W, H in SIZES:
        for name, fn in (("bilateral_blur", bench_blur), ("temporal_accum", bench_temporal)):
            r = fn(device, timer, W, H, args.runs)
            r["share"] = (float(r["upload"]) + float(r["readback"])) / float(r["full"])
            rows.append((name, W, H, r))
            print(f"{name:15s} {W}x{H}: " + ", ".join(f"{k} {v:.4g}" for k, v in r.items()), flush=True)
    atrous_rows = []
    for W, H in SIZES:
        r = bench_atrous(device, W, H, args.runs)
        atrous_rows.append((W, H, r))
        print(f"atrous_blur     {W}x{H}: " + ", ".join(f"{k} {v:.4g}" for k, v in r.items()), flush=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")

    blur_hd = next(r for n, W, H, r in rows if n == "bilateral_blur" and (W, H) == (1920, 1080))
    software = info.get("adapter_type") == "CPU" or "llvmpipe" in info.get("device", "")
    lines = [
        f"# wgpu passes vs torch ({info.get('device', '?')})",
        "",
        f"Date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}  ",
        f"Machine: {platform.platform()}, CPU {cpu_name()}, {os.cpu_count()} logical cores  ",
        f"Versions: Python {platform.python_version()}, torch {torch.__version__} "
        f"({torch.get_num_threads()} threads), wgpu-py {wgpu.__version__}, "
        f"torch_ssgi {torch_ssgi.__version__}  ",
        f"Adapter: {info.get('device')} / {info.get('description')} ({info.get('adapter_type')}, "
        f"{info.get('backend_type')})  ",
        f"Timing: dispatch from {'timestamp queries (ns)' if timer.timestamps else 'wall clock'}; "
        f"median (fastest) of {args.runs} runs after a warm-up. B = 1, C = 3, float32 tensors, kernel 5x5, "
        "seed sigmas. Produced by `benchmarks/bench_wgpu.py`.  ",
        f"Load average at the end of the run: {load:.2f} (other processes share this machine; the fastest "
        "run is the better estimate of the uncontended cost).",
        "",
        "| pass | size | dispatch ms | upload ms | readback ms | full call ms | upload+readback share "
        "| torch CPU ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, W, H, r in rows:
        lines.append(
            f"| {name} | {W}x{H} | {r['dispatch']:.1f} | {r['upload']:.1f} | {r['readback']:.1f} | "
            f"{r['full']:.1f} | {100 * r['share']:.1f}% | {r['torch']:.1f} |"
        )
    met_dispatch = float(blur_hd["dispatch"]) <= TARGET_DISPATCH_MS
    met_share = blur_hd["share"] <= TARGET_TRANSFER_SHARE
    lines += [
        "",
        "Targets (lavapipe, bilateral_blur at 1920x1080):",
        f"- dispatch <= {TARGET_DISPATCH_MS:.0f} ms: median {float(blur_hd['dispatch']):.1f} ms, "
        f"{'met' if met_dispatch else 'NOT met'} (fastest run {blur_hd['dispatch'].min:.1f} ms, "
        f"{'met' if blur_hd['dispatch'].min <= TARGET_DISPATCH_MS else 'NOT met'})"
        f"{'' if software else ' (not a software adapter)'}",
        f"- upload + pack + readback <= {100 * TARGET_TRANSFER_SHARE:.0f}% of the full call: "
        f"{100 * blur_hd['share']:.1f}%, {'met' if met_share else 'NOT met'}",
        "",
        "Upload is packing into the mapped staging buffer + the queue's copy to the textures (waited for); "
        "readback is `copy_texture_to_buffer` + map + row-padding strip + tensor. The full call also "
        "creates the encoder and bind groups, so it is a little more than the sum of the parts.",
        "",
        "A-trous filter, full calls (tensor in, tensor out) with the quality settings (4 passes of 3x3, "
        "`sigma_luminance=6`, `sigma_depth=0.03`, a given variance): without and with "
        "`depth_step_power=2, prefilter_luminance=True` (the luminance guide: one more dispatch), "
        "round-robin in one loop; the ratio is the median of the per-round ratios. Torch (CPU) runs "
        "after them.",
        "",
        "| size | wgpu ms | wgpu + options ms | options / plain | torch fused + options ms |",
        "|---|---|---|---|---|",
    ]
    for W, H, r in atrous_rows:
        lines.append(
            f"| {W}x{H} | {r['plain']:.1f} | {r['options']:.1f} | {r['ratio']:.3f} | {r['torch']:.1f} |"
        )
    tag = (
        "lavapipe"
        if "llvmpipe" in info.get("device", "")
        else "".join(c if c.isalnum() else "_" for c in info.get("device", "adapter").lower())[:40]
    )
    out = args.out or Path(__file__).parent / "results" / f"wgpu_{tag}.md"
    write_result(out, "\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
