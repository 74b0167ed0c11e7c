"""Issue 9 speed targets (obstacle courses), measured side by side in one run:

1. pre-processing a 10,000-point measured profile (envelope of the wheel circle, exact kinks,
   smoothed spline): ≤ 1 s (median of 5);
2. ``rover-opt climb`` for CEDRA (both torque modes, 1 mm bisection): its wall time and the
   number of steps tried;
3. a two-terrain study (the bump, and the bump with a 6 kg heavier body, aggregate worst)
   against its two single-terrain studies run one after the other: ≤ 2x their summed time
   (build + solve + verification, the same nodes and settings; median of 3).

Run: ``python benchmarks/bench_courses.py [--runs N] [--quick]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, median_time  # noqa: E402

from rover_opt.analysis.climb import climb_height  # noqa: E402
from rover_opt.design.study import run_study  # noqa: E402
from rover_opt.ground.features import Profile  # noqa: E402
from rover_opt.ground.terrain import Terrain  # noqa: E402
from rover_opt.rover.rover_file import load_rover  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def profile_case() -> Terrain:
    """10,000 points over 10 m of wavy ground with a 15 cm wall in it."""
    x = np.linspace(0.0, 10.0, 10_000)
    y = 0.02 * np.sin(7 * x) + 0.01 * np.sin(31 * x) + np.where(x >= 5.0, 0.15, 0.0)
    i = int(np.searchsorted(x, 5.0))
    xs = np.insert(x, i, 5.0)
    ys = np.insert(y, i, 0.02 * np.sin(35.0) + 0.01 * np.sin(155.0))
    order = np.argsort(xs, kind="stable")
    return Terrain(profile=Profile(tuple(xs[order]), tuple(ys[order])), name="measured")


def study_text(tmp: Path, name: str, terrains: str, nodes: int,
               rover: Path = ROOT / "configs" / "cedra.yaml") -> Path:
    base = (ROOT / "studies" / "cedra_energy.yaml").read_text()
    body = base[base.index("design:"):base.index("solver:")]
    text = (f"name: {name}\nrover: {rover}\nobjective: energy\n"
            f"{terrains}nodes: {nodes}\nverify_factor: 10\n{body}"
            "solver: {tol: 1.0e-6, max_iter: 500, backoff: 0.04}\n")
    p = tmp / f"{name}.yaml"
    p.write_text(text)
    return p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="40 nodes instead of 100")
    a = ap.parse_args()
    print(f"machine: {machine()}")

    # 1. Pre-processing a measured profile.
    med, times = median_time(lambda: profile_case().wheel_path(0.1, (-0.5, 10.5)), runs=5)
    path = profile_case().wheel_path(0.1, (-0.5, 10.5))
    print(f"10,000-point profile -> envelope path: median {med:.3f} s over 5 runs "
          f"({', '.join(f'{t:.3f}' for t in times)}); {len(path.envelope.pieces)} pieces, "
          f"{len(path.kinks)} kinks, smoothed within {path.departure.distance * 1e3:.3f} mm; "
          f"target <= 1 s: {'met' if med <= 1.0 else 'MISSED'}")

    # 2. Climbing.
    rover = load_rover(ROOT / "configs" / "cedra.yaml")
    t0 = time.perf_counter()
    res = climb_height(rover, tol=1e-3)
    t_climb = time.perf_counter() - t0
    print(f"climb (CEDRA, mu {res.mu}): optimal {res.height_m['optimal']:.4f} m = "
          f"{res.height_over_r['optimal']:.3f} r, equal {res.height_m['equal']:.4f} m = "
          f"{res.height_over_r['equal']:.3f} r; {len(res.evaluations)} steps tried in "
          f"{t_climb:.1f} s")

    # 3. A two-terrain study against its two single-terrain studies.
    nodes = 40 if a.quick else 100
    bump = ROOT / "configs" / "bump.yaml"
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        single_a = study_text(tmp, "nominal", f"terrain: {bump}\n", nodes)
        heavy = tmp / "cedra_loaded.yaml"
        heavy.write_text((ROOT / "configs" / "cedra.yaml").read_text().replace(
            "m_body: 20.0", "m_body: 26.0"))
        single_b = study_text(tmp, "loaded", f"terrain: {bump}\n", nodes, heavy)
        course = study_text(tmp, "course", f"terrains:\n  - {{file: {bump}}}\n"
                            f"  - {{file: {bump}, name: loaded, overrides: {{m_body: 26.0}}}}\n"
                            "aggregate: worst\n", nodes)
        singles, courses, statuses = [], [], []
        for k in range(a.runs):
            t0 = time.perf_counter()
            ra = run_study(single_a, out=tmp / f"a{k}", progress=False)
            rb = run_study(single_b, out=tmp / f"b{k}", progress=False)
            singles.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            rc = run_study(course, out=tmp / f"c{k}", progress=False)
            courses.append(time.perf_counter() - t0)
            statuses.append((ra.status, rb.status, rc.status))
        ms, mc = statistics.median(singles), statistics.median(courses)
        print(f"two single-terrain studies ({nodes} nodes each): median {ms:.1f} s "
              f"({', '.join(f'{t:.1f}' for t in singles)})")
        print(f"one two-terrain study (worst of both):          median {mc:.1f} s "
              f"({', '.join(f'{t:.1f}' for t in courses)})")
        print(f"ratio {mc / ms:.2f} (target <= 2: {'met' if mc <= 2 * ms else 'MISSED'}); "
              f"statuses {statuses[-1]}; course energy (worst) "
              f"{rc.summary.optimized['energy_J']:.4f} J, singles "
              f"{ra.summary.optimized['energy_J']:.4f} / "
              f"{rb.summary.optimized['energy_J']:.4f} J")


if __name__ == "__main__":
    main()
