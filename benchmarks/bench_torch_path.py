"""The quality filter on the torch path at 1920x1080, against the code of an earlier commit, in one run.

The real-render work added to the quality preset's spatial stage (emitter search and segment filter,
two formula options, the luminance guide); its target is that the torch path (``strategy="fused"``,
every stage in torch ops: what runs where gradients flow, on CUDA, or without a compiler) costs no more
per 1920x1080 frame than the filter of the commit the work started from (``--ref``, default
:data:`REF`). Timing the same settings on today's code would measure the settings, not the code, so
this script checks ``--ref`` out into a temporary git worktree and times both trees on the same input:

* the input: frame 0 of the rendered ``emitter`` scene at 2 spp (:func:`torch_ssgi.render.render_scene`,
  its on-disk cache) scaled to 1920x1080 (nearest), with its albedo;
* the call: ``SSGIDenoiser(preset="quality", enable_temporal=False, strategy="fused")`` with the albedo,
  under ``torch.no_grad()``, 2 threads; each tree's preset as that tree defines it;
* rounds: one fresh process per tree and round, alternating (``ref``, ``now``, ``ref``, ...), each a warm-up
  call and ``--calls`` timed calls; a round's figure is their median, the result the median over rounds and
  the per-round ratio ``now / ref`` (pairs run back to back, so the VM's drift cancels);
* a third process per round runs ``now`` with glibc's allocator told to keep freed memory
  (:data:`MALLOC_KEEP`): the torch path allocates frame-sized temporaries, and by default glibc hands
  them back to the system and page-faults them in again on the next allocation.

Run: ``.venv/bin/python benchmarks/bench_torch_path.py`` (``--ref``, ``--rounds``, ``--calls``). Needs the
repository's git history (a full clone). Writes ``benchmarks/results/torch_path.md``.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import torch
import torch.nn.functional as F
import typer
from _common import RESULTS, machine_header, write_result

app = typer.Typer(add_completion=False)
ROOT = Path(__file__).resolve().parent.parent
#: The last commit before the real renders (Mitsuba, emitters, the options): the issue's "today".
REF = "4880736"
SIZE = (1080, 1920)
#: glibc settings that keep freed memory in the process (no mmap for large blocks, no trimming).
MALLOC_KEEP = {"MALLOC_MMAP_THRESHOLD_": str(1 << 30), "MALLOC_TRIM_THRESHOLD_": str(1 << 32)}

# Run in a fresh interpreter with PYTHONPATH at one tree: times that tree's quality filter on the saved
# frame and prints {"ms": [...]}.
WORKER = """
import json, sys, time, torch
torch.set_num_threads(2)
from torch_ssgi import SSGIDenoiser
f = torch.load(sys.argv[1])
calls = int(sys.argv[2])
m = SSGIDenoiser(preset="quality", enable_temporal=False, strategy="fused")
args = (f["noisy"], f["depth"], f["normal"])
ms = []
with torch.no_grad():
    m(*args, albedo=f["albedo"])
    for _ in range(calls):
        t = time.perf_counter()
        m(*args, albedo=f["albedo"])
        ms.append((time.perf_counter() - t) * 1e3)
print(json.dumps({"ms": ms}))
"""


def _frame(path: Path) -> None:
    """Saves the emitter render's frame 0 scaled to 1920x1080 at ``path``."""
    from torch_ssgi.render import LowReferenceWarning, render_scene
    from torch_ssgi.scenes import builtin_scene

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LowReferenceWarning)
        f = render_scene(builtin_scene("emitter"), spp=2, frames=1)[0]

    def up(t):
        return F.interpolate(t.float(), size=SIZE, mode="nearest").contiguous()

    torch.save({k: up(getattr(f, k)) for k in ("noisy", "depth", "normal", "albedo")}, path)


def _run(tree: Path, frame: Path, calls: int, env_extra: dict[str, str] | None = None) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree), **(env_extra or {})}
    out = subprocess.run(
        [sys.executable, "-c", WORKER, str(frame), str(calls)],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"the worker for {tree} failed:\n{out.stderr[-2000:]}")
    return statistics.median(json.loads(out.stdout.strip().splitlines()[-1])["ms"])


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, check=True).stdout


@app.command()
def main(
    ref: str = typer.Option(REF, help="the commit to time against"),
    rounds: int = typer.Option(6, min=1, help="alternating rounds (a fresh process per tree and round)"),
    calls: int = typer.Option(5, min=1, help="timed calls per process (after one warm-up call)"),
) -> None:
    ref_full = _git("rev-parse", "--verify", f"{ref}^{{commit}}").strip()
    head = _git("rev-parse", "HEAD").strip()
    with tempfile.TemporaryDirectory(prefix="torch_ssgi_ref_") as tmp:
        tree = Path(tmp) / "ref"
        _git("worktree", "add", "--detach", "-q", str(tree), ref_full)
        try:
            frame = Path(tmp) / "frame.pt"
            _frame(frame)
            times: dict[str, list[float]] = {"ref": [], "now": [], "keep": []}
            for r in range(rounds):
                times["ref"].append(_run(tree, frame, calls))
                times["now"].append(_run(ROOT, frame, calls))
                times["keep"].append(_run(ROOT, frame, calls, MALLOC_KEEP))
                ref_ms, now_ms, keep_ms = (times[k][-1] for k in ("ref", "now", "keep"))
                print(f"round {r + 1}: ref {ref_ms:.0f}, now {now_ms:.0f}, kept {keep_ms:.0f} ms", flush=True)
        finally:
            _git("worktree", "remove", "--force", str(tree))
    write_results(times, ref_full, head, rounds, calls)


def write_results(times, ref_full, head, rounds, calls):
    ratios = [n / r for n, r in zip(times["now"], times["ref"], strict=True)]
    ratio = statistics.median(ratios)
    keep_ratio = statistics.median([k / n for k, n in zip(times["keep"], times["now"], strict=True)])
    ref_ms, now_ms = statistics.median(times["ref"]), statistics.median(times["now"])
    keep_ms = statistics.median(times["keep"])
    met = ratio <= 1.05
    subject = _git("log", "-1", "--format=%s", ref_full).strip()
    lines = [
        "# The quality filter on the torch path against an earlier commit (benchmarks/bench_torch_path.py)",
        "",
        machine_header(
            {
                "ref": f"{ref_full[:10]} ({subject[:80]})",
                "now": head[:10],
                "command": "benchmarks/bench_torch_path.py " + " ".join(sys.argv[1:]),
            }
        ),
        "",
        '`SSGIDenoiser(preset="quality", enable_temporal=False, strategy="fused")` with the albedo, '
        "1920x1080 float32 (the rendered emitter frame at 2 spp, scaled), no grad, 2 threads; "
        "each tree's own preset. "
        f"{rounds} rounds, one fresh process per tree and round, alternating; per process the median of "
        f"{calls} calls after a warm-up.",
        "",
        "| round | ref (ms) | now (ms) | now / ref | now, freed memory kept (ms) | kept / now |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for i, (r, n, k) in enumerate(zip(times["ref"], times["now"], times["keep"], strict=True)):
        lines.append(f"| {i + 1} | {r:.0f} | {n:.0f} | {n / r:.3f} | {k:.0f} | {k / n:.3f} |")
    lines += [
        f"| **median** | **{ref_ms:.0f}** | **{now_ms:.0f}** | **{ratio:.3f}** | **{keep_ms:.0f}** | "
        f"**{keep_ratio:.3f}** |",
        "",
        f"Target: the torch path's time no worse than the reference's (5% tolerance for the VM's noise): "
        f"median ratio {ratio:.3f} -> {'met' if met else 'NOT met'}.",
        "",
        "`now, freed memory kept`: the same process with "
        + ", ".join(f"`{k}={v}`" for k, v in MALLOC_KEEP.items())
        + " (glibc keeps freed frames instead of returning them to the system and faulting them in again).",
        "",
    ]
    write_result(RESULTS / "torch_path.md", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    app()
