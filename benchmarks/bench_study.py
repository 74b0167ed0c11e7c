"""Issue 27 goal 1: a whole study within 1.5× of its solve (verification, metrics and outputs
together no more than half of Ipopt's solve).

Each study runs as ``rover-opt study`` does (``run_study``: load, build, solve, the simulator's
re-run of both designs on the fine grid, metrics, tables and figures written), in this
process after one untimed warm-up run of each (imports, the kernel and callback caches), and
its wall time is set against the solve Ipopt reported (``solve_seconds``) in the same run.
Median of ``--runs``; the parts are from the run's summary.

Run: ``python benchmarks/bench_study.py [--runs 3] [STUDY ...]`` (default: the shipped
single-terrain studies that solve within a minute)
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rover_opt.design.study import run_study  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ("cedra_energy", "cedra_peak_torque", "cedra_cg_straightness",
           "cedra_equal_torques", "rocker_bogie_energy", "six_wheeler_energy", "cedra_sand",
           "cedra_side_slope")


def once(path: Path) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_study(path, out=Path(tmp) / "run", progress=False)
        wall = time.perf_counter() - t0
        summary = json.loads((Path(tmp) / "run" / "summary.json").read_text())
    return {"wall": wall, "solve": summary["solve_seconds"], "build": summary["build_seconds"],
            "before_writing": summary["wall_seconds"], "status": res.status}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("studies", nargs="*", default=list(DEFAULT))
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    print(f"{'study':<24}{'wall s':>8}{'solve s':>9}{'ratio':>7}{'build':>7}{'verify':>8}"
          f"{'write':>7}  status")
    for name in args.studies:
        path = ROOT / "studies" / f"{name}.yaml"
        once(path)  # warm-up: imports, caches
        runs = [once(path) for _ in range(args.runs)]
        med = {k: statistics.median(r[k] for r in runs)
               for k in ("wall", "solve", "build", "before_writing")}
        verify = med["before_writing"] - med["solve"] - med["build"]
        write = med["wall"] - med["before_writing"]
        print(f"{name:<24}{med['wall']:>8.2f}{med['solve']:>9.2f}"
              f"{med['wall'] / med['solve']:>7.2f}{med['build']:>7.2f}{verify:>8.2f}"
              f"{write:>7.2f}  {runs[-1]['status']}")
    print("goal: ratio ≤ 1.5")


if __name__ == "__main__":
    main()
