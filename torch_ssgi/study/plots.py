"""The study's PNG plots (matplotlib, Agg): error vs time, PSNR vs time per scene, scaling."""

from __future__ import annotations

from pathlib import Path

from .options import TEMPORAL_MODES
from .pareto import THEN, frame_times, pareto, psnr_front, quality_rows

#: Scenes per row of the PSNR-vs-time figure.
PANELS_PER_ROW = 3

GROUP_STYLE = {
    "kernel": ("tab:blue", "o"),
    "strategy": ("tab:orange", "s"),
    "dtype": ("tab:red", "v"),
    "passes": ("tab:purple", "D"),
    "backend": ("tab:green", "^"),
    "peer": ("tab:gray", "X"),
    "atrous": ("tab:olive", "*"),
    "temporal": ("tab:brown", "P"),
    "denoiser": ("crimson", "h"),
    "oidn": ("darkgreen", "p"),
}


def write_plots(results: dict, out: Path, suffix: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    blur = results["blur"]
    sizes = list(dict.fromkeys(r["size"] for r in blur))
    # 1. error vs time, Pareto front
    fig, axes = plt.subplots(1, len(sizes), figsize=(7.5 * len(sizes), 6), squeeze=False)
    for ax, size in zip(axes[0], sizes, strict=True):
        rows = [r for r in blur if r["size"] == size and r["rel_l2_err"] is not None]
        for group, (color, marker) in GROUP_STYLE.items():
            pts = [r for r in rows if r["group"] == group]
            if pts:
                ax.scatter(
                    [r["median_ms"] for r in pts],
                    [max(r["rel_l2_err"], 1e-12) for r in pts],
                    c=color,
                    marker=marker,
                    s=45,
                    label=group,
                    alpha=0.85,
                )
        front = pareto([(r["median_ms"], max(r["rel_l2_err"], 1e-12), r["config"]) for r in rows])
        ax.plot(
            [t for t, _, _ in front],
            [e for _, e, _ in front],
            "k--o",
            lw=1,
            ms=13,
            mfc="none",
            label="Pareto front",
        )
        for t, e, name in front:
            ax.annotate(name, (t, e), textcoords="offset points", xytext=(5, 4), fontsize=8)
        for r in rows:
            on_front = any(name == r["config"] for _, _, name in front)
            if r["group"] in ("dtype", "backend", "peer", "atrous") and r["kernel"] == 5 and not on_front:
                ax.annotate(
                    r["config"],
                    (r["median_ms"], max(r["rel_l2_err"], 1e-12)),
                    textcoords="offset points",
                    xytext=(5, -10),
                    fontsize=7,
                    color="dimgray",
                )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("median time per frame (ms, log)")
        ax.set_ylabel("relative L2 error vs float64 of the same formula (log)")
        ax.set_title(f"blur: error vs time, {size}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    name = f"accuracy_vs_time_error{suffix}.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    names.append(name)
    # 2. PSNR vs time per scene
    q = quality_rows(results)
    times = frame_times(results)
    scenes = list(dict.fromkeys(r["scene"] for r in q))
    cols = min(len(scenes), PANELS_PER_ROW)
    rows_n = -(-len(scenes) // cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(7 * cols, 6.5 * rows_n), squeeze=False)
    for ax in axes.flat[len(scenes) :]:
        ax.set_visible(False)
    group_of = {r["config"]: r["group"] for r in blur + results.get("denoisers", [])}
    modes = {r["config"]: r for r in results["temporal"]}
    mode_of = {
        r["config"]: modes[r["config"].partition(THEN)[2]]
        for r in q
        if r["config"].partition(THEN)[2] in modes
    }
    for ax, scene in zip(axes.flat, scenes, strict=False):
        rows = [r for r in q if r["scene"] == scene and r["config"] in times and r["psnr"] is not None]
        for group, (color, marker) in GROUP_STYLE.items():
            pts = [r for r in rows if group_of.get(r["config"]) == group]
            if pts:
                ax.scatter(
                    [times[r["config"]] for r in pts],
                    [r["psnr"] for r in pts],
                    c=color,
                    marker=marker,
                    s=45,
                    label=group,
                    alpha=0.85,
                )
            on_front = {name for _, _, name in psnr_front(results, scene)}
            for r in pts:
                front_pt = r["config"] in on_front
                ax.annotate(
                    r["config"],
                    (times[r["config"]], r["psnr"]),
                    textcoords="offset points",
                    xytext=(4, 3),
                    fontsize=7 if front_pt else 5.5,
                    color="black" if front_pt else "dimgray",
                )
        # temporal settings (after the k5 blur): colour = mode, size = blend factor, hollow = wgpu, no text
        for i, mode in enumerate(TEMPORAL_MODES):
            for backend, face in (("torch", None), ("wgpu", "none")):
                pts = [
                    r
                    for r in rows
                    if r["config"] in mode_of
                    and mode_of[r["config"]]["mode"] == mode
                    and mode_of[r["config"]]["backend"] == backend
                ]
                if not pts:
                    continue
                color = ("tab:cyan", "navy", "magenta", "black")[i % 4]
                ax.scatter(
                    [times[r["config"]] for r in pts],
                    [r["psnr"] for r in pts],
                    marker="P",
                    s=[40 + 400 * mode_of[r["config"]]["blend"] for r in pts],
                    alpha=0.8,
                    facecolors=face or color,
                    edgecolors=color,
                    label=f"k5 -> {mode.lstrip('+ ')}" + (" (wgpu)" if backend == "wgpu" else ""),
                )
        qfront = psnr_front(results, scene)
        ax.step(
            [t for t, _, _ in qfront],
            [p for _, p, _ in qfront],
            "k--",
            where="post",
            lw=1,
            label="Pareto front",
        )
        ax.scatter(
            [t for t, _, _ in qfront], [p for _, p, _ in qfront], s=170, facecolors="none", edgecolors="k"
        )
        noisy = next((r["psnr"] for r in q if r["scene"] == scene and r["config"] == "noisy input"), None)
        if noisy is not None:
            ax.axhline(noisy, color="k", ls=":", lw=1, label="noisy input")
        ax.set_xscale("log")
        ax.set_xlabel(f"time per frame at {sizes[-1]} (ms, log)")
        ax.set_ylabel("mean PSNR vs ground truth (dB)")
        ax.set_title(f"scene {scene} (temporal: marker size = blend factor)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6.5, loc="lower right", ncol=2)
    fig.tight_layout()
    name = f"accuracy_vs_time_psnr{suffix}.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    names.append(name)
    # 3. scaling
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.5))
    sc, fits = results["scaling"], results["fits"]
    for i, (case, fit) in enumerate(fits["pixels"].items()):
        color = f"C{i}"
        pts = [(r["pixels"], r["median_ms"]) for r in sc if r["config"] == case]
        ax1.plot(
            [p / 1e6 for p, _ in pts],
            [t for _, t in pts],
            "o",
            color=color,
            label=f"{case}: fit {fit['slope'] * 1e6:.0f} ns/px, log-log exp. {fit['loglog_exponent']:.2f}",
        )
        ref_p, ref_t = min(pts, key=lambda pt: abs(pt[0] - 1920 * 1080))
        xs = [pts[0][0], pts[-1][0]]
        ax1.plot([p / 1e6 for p in xs], [ref_t * p / ref_p for p in xs], ":", color=color, lw=1)
    ax1.set_xscale("log")
    ax1.set_yscale("log")
    ax1.set_xlabel("megapixels (log)")
    ax1.set_ylabel("median ms (log)")
    ax1.set_title("time vs pixel count (dotted: proportional to pixels, through 1920x1080)")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    for i, (case, fit) in enumerate(fits["kernel"].items()):
        ks = [k for k, _ in fit["points"]]
        ax2.plot(
            ks,
            [t for _, t in fit["points"]],
            "o",
            color=f"C{i}",
            label=f"{case}: {fit['slope']:.1f} ms per tap (R^2 {fit['r2']:.3f})",
        )
        ax2.plot(ks, [fit["intercept"] + fit["slope"] * k * k for k in ks], "-", color=f"C{i}", lw=1)
    ax2.set_yscale("log")
    ax2.set_xticks(sorted({k for f in fits["kernel"].values() for k, _ in f["points"]}))
    ax2.set_xlabel("kernel size k")
    ax2.set_ylabel(f"median ms at {sizes[-1]} (log)")
    ax2.set_title("time vs kernel size (lines: fit t = a + b*k^2)")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    name = f"accuracy_vs_time_scaling{suffix}.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    names.append(name)
    return names
