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


def side_by_side(old, new, runs: int) -> tuple[float, float, list, list]:
    """Medians (s) of ``old()`` and ``new()``, alternated run by run after one warm-up each."""
    old(), new()
    to, tn = [], []
    for _ in range(runs):
        for fn, acc in ((old, to), (new, tn)):
            t0 = time.perf_counter()
            fn()
            acc.append(time.perf_counter() - t0)
    return statistics.median(to), statistics.median(tn), to, tn


def machine() -> str:
    return (f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, "
            f"Python {platform.python_version()}, CasADi {casadi.__version__}, "
            f"numpy {numpy.__version__}").replace("  ", " ")


def solve_studies(paths: dict, runs: int) -> dict[str, float]:
    """Build each study's NLP once (compiled callbacks: with ``compile: auto`` one study could
    run compiled from an earlier cache and another not), then solve all ``runs`` times from
    their starts, interleaved; print each one's size, iterations, build and solve times side
    by side. ``paths``: name → study file. Returns each one's median solve time, s."""
    from rover_opt.design.study import load_study, prepare

    preps = {}
    for name, path in paths.items():
        t0 = time.perf_counter()
        st, rover, terrain = load_study(path)
        preps[name] = (st, prepare(st, rover, terrain, compiled=True), time.perf_counter() - t0)
    times: dict[str, list[float]] = {k: [] for k in preps}
    info = {}
    for _ in range(runs):
        for name, (st, prep, _) in preps.items():
            t0 = time.perf_counter()
            info[name] = prep.problem.solve(st.weights, tol=st.tol, max_iter=st.max_iter)
            times[name].append(time.perf_counter() - t0)
    print(f"machine: {machine()}")
    med = {k: statistics.median(v) for k, v in times.items()}
    width = max(len(k) for k in preps)
    for name, (_st, _prep, build) in preps.items():
        r = info[name]
        print(f"{name:>{width}}: {r.status}, {r.stats['iterations']} iterations, "
              f"{r.stats['n_variables']} variables, {r.stats['n_constraints']} constraints, "
              f"compiled {r.stats['compiled_callbacks']}; build {build:.2f} s, solve median "
              f"{med[name]:.2f} s over {runs} ({', '.join(f'{t:.2f}' for t in times[name])})")
    return med
