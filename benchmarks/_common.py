"""Benchmark helpers for the scripts in this folder (one definition, in :mod:`torch_ssgi.benchtools`)."""

from __future__ import annotations

from pathlib import Path

from torch_ssgi.benchtools import cpu_name, interleaved_ms, machine_header, median_ms, peak_extra_bytes

RESULTS = Path(__file__).resolve().parent / "results"

__all__ = ["RESULTS", "cpu_name", "interleaved_ms", "machine_header", "median_ms", "peak_extra_bytes"]
