"""Issue 12 targets: the compiled traction controller per call against the Python controller
per state (assemble warm-started + evaluate + TractionController.solve) along CEDRA's
reference crossing of the bump at its drive speed (1 mm spacing); goal ≥ 100× and a worst
call ≤ 20 µs.

Run: ``python benchmarks/bench_codegen.py`` (needs cc)
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, median_time  # noqa: E402

from rover_opt import RoverModel, load_rover, load_terrain  # noqa: E402
from rover_opt.codegen import bench_harness, build_harness, codegen_traction  # noqa: E402
from rover_opt.traction import TractionController  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    model = RoverModel(load_rover(ROOT / "configs/cedra.yaml"),
                       load_terrain(ROOT / "configs/bump.yaml"))
    th = model.theta0
    lo, hi = model.kin.route(th)
    n = int(round((hi - lo) / 1e-3)) + 1
    xs = np.linspace(lo, hi, n)
    u = model.rover.drive.speed
    ctl = TractionController(model)
    kin = model.kin

    def python_crossing() -> None:
        c = kin.assemble(xs[0], th)
        for i in range(n):
            if i:
                c = kin._advance(c, xs[i - 1], xs[i], th)
            ctl.solve(model.evaluate(c, th), u)

    t_py, _ = median_time(python_crossing, runs=3, warmup=0)
    with tempfile.TemporaryDirectory() as d:
        codegen_traction(model, d)
        exe, _ = build_harness(d)
        runs = [bench_harness(exe, n, 5) for _ in range(5)]
    med = float(np.median([r["median_us"] for r in runs]))
    p99 = float(np.median([r["p99_us"] for r in runs]))
    worst = max(r["worst_us"] for r in runs)
    py_us = t_py / n * 1e6
    print(f"machine: {machine()}  ({time.strftime('%Y-%m-%d')})")
    print(f"route: {n} states at 1 mm, {u:g} m/s, u̇ = 0")
    print("| measure | Python | compiled C | ratio | target |\n|---|---:|---:|---:|---|")
    print(f"| per state, median [µs] | {py_us:.0f} | {med:.1f} | {py_us / med:.0f}× | ≥ 100× |")
    print(f"| per state, p99 [µs] | | {p99:.1f} | | |")
    print(f"| per state, worst of {5 * 5 * n} calls [µs] | | {worst:.1f} | | ≤ 20 |")


if __name__ == "__main__":
    main()
