"""Timing helpers shared by the benchmark scripts."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable

import casadi
import numpy


def median_time(fn: Callable[[], object], runs: int = 7, warmup: int = 1) -> tuple[float, list]:
    """Median wall time of ``fn`` over ``runs`` calls (after ``warmup`` untimed ones), s."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def machine() -> str:
    return (f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
            f"Python {platform.python_version()}, CasADi {casadi.__version__}, "
            f"numpy {numpy.__version__}").replace("  ", " ")
