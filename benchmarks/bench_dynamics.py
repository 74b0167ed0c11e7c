"""Issue 2 speed targets, median of 7 runs:

- Kane terms plus ground-force maps at one state, evaluated along a route with ``map``:
  ≤ 20 µs per state;
- a whole inverse-dynamics run over the bump at 1 mm steps (assembly, terms, QP): ≤ 2 s;
- beside them, the paper's rejected route: N(q) by finite differences of G (two extra
  assemblies and rate solves per state).

Run: ``python benchmarks/bench_dynamics.py``
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, median_time  # noqa: E402

from rover_opt import RoverModel, load_rover, load_terrain  # noqa: E402
from rover_opt.analysis.simulate import build_route, inverse_dynamics  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    model = RoverModel(load_rover(ROOT / "configs/cedra.yaml"),
                       load_terrain(ROOT / "configs/bump.yaml"))
    th = model.theta0
    route = build_route(model, th, step=1e-3)
    C = route.C
    n = len(C)
    f = model.route_map(n)
    t_map, _ = median_time(lambda: f(C.T, th))
    one = model.terms
    t_one, _ = median_time(lambda: [one(C[i], th) for i in range(0, n, 10)])
    t_inv, _ = median_time(lambda: inverse_dynamics(model, th, step=1e-3), runs=5)
    t_march, _ = median_time(lambda: model.kin.march(route.xs, th), runs=5)

    # The paper's rejected route: N from finite differences of G along the path.
    kin = model.kin

    def n_by_fd(c: np.ndarray, h: float = 1e-6) -> float:
        G = kin.rates(c, th)
        out = []
        for sgn in (-1, 1):
            cc = kin.assemble(c[kin.ref] + sgn * h * G[kin.ref], th, c + sgn * h * G)
            out.append(float(model.terms(c=cc, theta=th)["M"]))
        return 0.25 * (out[1] - out[0]) / h  # N = ½ dM/dσ

    sample = C[::50]
    t_fd, _ = median_time(lambda: [n_by_fd(c) for c in sample], runs=5)
    n_exact = np.asarray(f(c=C.T, theta=th)["N"]).ravel()[::50]
    err = max(abs(n_by_fd(c) - e) / max(abs(e), 1.0) for c, e in zip(sample, n_exact,
                                                                        strict=True))
    rows = [
        ("terms + ground-force maps, mapped over the route", t_map / n * 1e6, "µs/state", "≤ 20"),
        ("terms + maps, one call per state (no map)", t_one / len(range(0, n, 10)) * 1e6,
         "µs/state", ""),
        ("N by finite differences of G (paper's rejected route)", t_fd / len(sample) * 1e6,
         "µs/state", f"rel. error {err:.1e}"),
        ("assembly march, 1 mm steps", t_march, "s", f"{n} states"),
        ("whole inverse run over the bump, 1 mm steps", t_inv, "s", "≤ 2"),
    ]
    print(f"machine: {machine()}")
    print(f"route: {n} states at 1 mm, {model.kane_rows.n_instructions()} SX instructions "
          "in the Kane rows")
    print("| measure | median | unit | target / note |\n|---|---:|---|---|")
    for name, v, unit, note in rows:
        print(f"| {name} | {v:.3g} | {unit} | {note} |")


if __name__ == "__main__":
    main()
