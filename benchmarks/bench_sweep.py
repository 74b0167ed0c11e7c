"""Issue 4 speed targets: an 11-point energy–peak-torque front (full study settings: 100
nodes, every point verified on 1,000 states) in ≤ 90 s on the 2-core machine, and 2 workers
≥ 1.6× faster than 1. Median of ``--runs`` runs of each (fresh stores).

Run: ``python benchmarks/bench_sweep.py [--runs N] [--points N]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rover_opt.design.sweep import is_monotone, run_pareto  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--points", type=int, default=11)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    res = {}
    for workers in (1, 2):
        times = []
        for _ in range(args.runs):
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                r = run_pareto(ROOT / "studies/cedra_energy.yaml", ("energy", "peak_torque"),
                               args.points, out=Path(d) / "p", workers=workers, progress=False)
                times.append(time.perf_counter() - t0)
                ok = int((r.front["status"] == "optimal").sum())
                print(f"workers={workers}: {times[-1]:.1f} s, {ok}/{args.points} optimal, "
                      f"monotone={is_monotone(r.front)}", flush=True)
        res[workers] = statistics.median(times)
    print(f"| {args.points}-point front, 1 worker | {res[1]:.1f} s |")
    print(f"| {args.points}-point front, 2 workers | {res[2]:.1f} s (target ≤ 90 s) |")
    print(f"| speed-up of 2 workers | {res[1] / res[2]:.2f}× (target ≥ 1.6×) |")


if __name__ == "__main__":
    main()
