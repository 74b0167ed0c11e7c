"""Issue 27 goal 1: μ_req along a route at least 10× faster than one LP sequence per state.

The old path is the per-state Dinkelbach method (``FrictionSolver.at`` in a loop, selected by
``use_kernels(False)``); the new one batches each of its steps over all states into one mapped
qpOASES call (``FrictionSolver.route``). Both run on the same route terms in this one process,
alternating run by run; each figure is the median of ``--runs`` runs. The largest difference
between the two paths' values is printed beside each ratio.

Run: ``python benchmarks/bench_mu.py [--runs 5] [--states 1000]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, side_by_side  # noqa: E402

from rover_opt import RoverModel, load_rover, load_terrain  # noqa: E402
from rover_opt.analysis.friction import FrictionSolver, exact_model  # noqa: E402
from rover_opt.core.compiled import use_kernels  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CASES = [("cedra", "bump", 0.0), ("cedra", "bump", 0.3), ("cedra", "step", 0.0),
         ("rocker_bogie", "bump", 0.0), ("six_wheeler", "two_bumps", 0.0)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--states", type=int, default=1000)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    print(f"{'rover':<13}{'terrain':<11}{'u m/s':>6}{'states':>8}{'per state s':>13}"
          f"{'batched s':>11}{'ratio':>7}{'max |Δμ|':>11}")
    ratios = []
    for rover, terrain, speed in CASES:
        m = RoverModel(load_rover(ROOT / "configs" / f"{rover}.yaml"),
                       load_terrain(ROOT / "configs" / f"{terrain}.yaml"))
        m = exact_model(m) if speed == 0 else m
        xs = np.linspace(*m.kin.route(m.theta0), args.states)
        T = m.evaluate_route(m.kin.march(xs, m.theta0), m.theta0)
        solver = FrictionSolver(m)

        def old(solver=solver, T=T, speed=speed):
            with use_kernels(False):
                return solver.route(T, speed)

        o, n, *_ = side_by_side(old, lambda solver=solver, T=T, speed=speed:
                                solver.route(T, speed), args.runs)
        a, b = solver.route(T, speed), old()
        fin = np.isfinite(a[0]) & np.isfinite(b[0])
        diff = float(np.max(np.abs(a[0][fin] - b[0][fin]), initial=0.0))
        ratios.append(o / n)
        print(f"{rover:<13}{terrain:<11}{speed:>6.2f}{len(T):>8}{o:>13.3f}{n:>11.3f}"
              f"{o / n:>7.1f}{diff:>11.1e}")
    print(f"least ratio {min(ratios):.1f} (goal ≥ 10)")


if __name__ == "__main__":
    main()
