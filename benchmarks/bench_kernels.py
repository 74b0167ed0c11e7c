"""Issue 12 part 2: compiled kernels and batched traction QPs against the legacy path.

Goals: route terms compiled against the VM ≥ 3×; the whole inverse run ≥ 2×. Beside them the
verifier (``evaluate_design`` on the reference design, 1,000 states).

The legacy path is today's code kept in the package: the LAPACK LU terms in CasADi's virtual
machine, the Python Newton march and one traction QP per state (``use_kernels(False)``).
Both paths run in this one process, alternating run by run, so load on the shared machine
hits both alike; each figure is the median of ``--runs`` runs (default 5), and the ratio is
old median over new median. Compiling happens before the timing (the cache makes it a
one-off per rover and terrain); its time is printed.

Run: ``python benchmarks/bench_kernels.py [--runs 5]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, side_by_side  # noqa: E402

from rover_opt import RoverModel, load_rover, load_terrain  # noqa: E402
from rover_opt.analysis.simulate import build_route, inverse_dynamics  # noqa: E402
from rover_opt.core import compiled as comp  # noqa: E402
from rover_opt.core.compiled import use_kernels  # noqa: E402
from rover_opt.design.limits import Limits  # noqa: E402
from rover_opt.design.verify import evaluate_design  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    runs = ap.parse_args().runs
    model = RoverModel(load_rover(ROOT / "configs/cedra.yaml"),
                       load_terrain(ROOT / "configs/bump.yaml"))
    th = model.theta0
    t0 = time.perf_counter()
    compiled = model.compile_kernels()
    ker = model.kernel("terms")
    t_compile = time.perf_counter() - t0
    route = build_route(model, th, step=1e-3)
    C = route.C
    n = len(C)
    new_map, vm_map, lu_map = ker.map(n), model.terms.map(n), model.terms_lu.map(n)

    rows = []
    o, w, *_ = side_by_side(lambda: lu_map(C.T, th), lambda: new_map(C.T, th), runs)
    rows.append(("route terms: compiled vs legacy VM (LAPACK LU MX)", o, w, "≥ 3×"))
    o, w, *_ = side_by_side(lambda: vm_map(C.T, th), lambda: new_map(C.T, th), runs)
    rows.append(("route terms: compiled vs the same SX function in the VM", o, w, ""))

    def march():
        model.kin.march(route.xs, th)

    def inverse():
        inverse_dynamics(model, th, step=1e-3)

    def legacy(fn):
        def run():
            with use_kernels(False):
                fn()
        return run

    o, w, *_ = side_by_side(legacy(march), march, runs)
    rows.append(("assembly march, 1 mm", o, w, ""))
    o, w, *_ = side_by_side(legacy(inverse), inverse, runs)
    rows.append((f"whole inverse run, 1 mm ({n} states)", o, w, "≥ 2×"))

    limits = Limits.for_rover(model.rover)
    span = model.kin.route(th)

    def verify():
        evaluate_design(model, th, model.rover.drive.speed, span, 1000, limits)

    o, w, *_ = side_by_side(legacy(verify), verify, max(3, runs // 2))
    rows.append(("verifier evaluate_design, reference, 1,000 states", o, w, ""))

    print(f"machine: {machine()}")
    print(f"kernels: {'compiled C' if compiled else 'VM fallback (no compiler)'}; compiling "
          f"terms + march step took {t_compile:.2f} s (0 when cached); cache "
          f"{comp.cache_dir()}; {comp.STATS}")
    print(f"median of {runs} runs (verifier {max(3, runs // 2)}), old and new alternated")
    print("| measure | old (s) | new (s) | ratio | goal |\n|---|---:|---:|---:|---|")
    for name, o, w, goal in rows:
        print(f"| {name} | {o:.4g} | {w:.4g} | {o / w:.2f}× | {goal} |")


if __name__ == "__main__":
    main()
