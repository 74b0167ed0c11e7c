"""Issue 27 goal 2: ``climb`` at least 5× faster for CEDRA, the rocker-bogie and a rover of
one's own (the six-wheeler, shipped as a description only).

The old path is the climb as it was: μ_req state by state (``FrictionSolver.batched =
False``) and the equal-torque bisection started afresh between 0 and the optimal height. The
new one batches μ_req over each crossing and starts the equal-torque bisection from what the
optimal one's evaluations already say (both modes are computed at every height). Both run in
this one process, alternating run by run (median of ``--runs``); the kernels of every step
height are compiled and cached by a first, untimed run, so neither pays a compile. Each new
bracket (highest step crossed, lowest not crossed) must contain the old height.

Run: ``python benchmarks/bench_climb.py [--runs 3] [--tol 0.001]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np  # noqa: E402
from common import machine, side_by_side  # noqa: E402

from rover_opt import load_rover  # noqa: E402
from rover_opt.analysis import climb as climb_mod  # noqa: E402
from rover_opt.analysis.friction import MODES, FrictionSolver  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROVERS = ("cedra", "rocker_bogie", "six_wheeler")


def old_climb(rover, tol: float):
    """The previous climb_height: per-state μ_req, the equal mode bisected in [0, h_opt]."""
    FrictionSolver.batched = False
    try:
        names = list(rover.parameters)
        th = np.array(list(rover.parameters.values()), float)
        r = float(th[names.index(rover.wheel_radius)])
        mu, hi_lim, cache = rover.ground.mu, 4 * r, {}

        def need(h):
            if h not in cache:
                cache[h] = climb_mod.step_need(rover, h, 0.0, 2e-3, th)
            return cache[h]

        heights = {}
        for k, mode in enumerate(MODES):
            lo, hi = 0.0, hi_lim
            if mode == "equal" and heights["optimal"] < hi_lim:
                hi = heights["optimal"]
                if need(hi)[k] <= mu:
                    heights[mode] = hi
                    continue
            elif need(hi)[k] <= mu:
                heights[mode] = hi
                continue
            while hi - lo > tol:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if need(mid)[k] <= mu else (lo, mid)
            heights[mode] = lo
        return heights, len(cache)
    finally:
        FrictionSolver.batched = True


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--tol", type=float, default=1e-3)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    print(f"{'rover':<14}{'old s':>8}{'new s':>8}{'ratio':>7}{'steps old':>10}{'new':>5}"
          f"   heights old → new bracket (optimal; equal), m")
    ratios = []
    for name in ROVERS:
        rover = load_rover(ROOT / "configs" / f"{name}.yaml")
        res: dict = {}

        def new(rover=rover, res=res):
            res["new"] = climb_mod.climb_height(rover, tol=args.tol)

        def old(rover=rover, res=res):
            res["old"] = old_climb(rover, args.tol)

        o, n, *_ = side_by_side(old, new, args.runs)
        (h_old, n_old), c = res["old"], res["new"]
        for m in MODES:
            lo, hi = c.bracket[m]
            if not (lo - 1e-12 <= h_old[m] <= hi + 1e-12 or h_old[m] == c.upper_bound_m):
                raise SystemExit(f"{name} {m}: old height {h_old[m]} outside the new "
                                 f"bracket {c.bracket[m]}")
        ratios.append(o / n)
        brk = "; ".join(f"{h_old[m]:.4f} → [{c.bracket[m][0]:.4f}, {c.bracket[m][1]:.4f}]"
                        for m in MODES)
        print(f"{name:<14}{o:>8.2f}{n:>8.2f}{o / n:>7.1f}{n_old:>10}{len(c.evaluations):>5}"
              f"   {brk}")
    print(f"least ratio {min(ratios):.1f} (goal ≥ 5)")


if __name__ == "__main__":
    main()
