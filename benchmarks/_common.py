"""Benchmark helpers for the scripts in this folder (one definition, in :mod:`torch_ssgi.benchtools`)."""

from __future__ import annotations

import os
from pathlib import Path

from torch_ssgi.benchtools import cpu_name, interleaved_ms, machine_header, median_ms, peak_extra_bytes

RESULTS = Path(__file__).resolve().parent / "results"

__all__ = [
    "RESULTS",
    "cpu_name",
    "interleaved_ms",
    "machine_header",
    "median_ms",
    "peak_extra_bytes",
    "write_result",
]


def write_result(path: Path, text: str) -> Path:
    """Writes a results file whole or not at all: into a hidden temporary beside it, then renamed over it,
    so an interrupted run leaves the previous file as it was. Creates the folder. Returns ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path
