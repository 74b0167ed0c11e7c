"""Issue 12, the design NLP: where a solve of the energy study at 100 nodes spends its time, and
the energy study build + solve with the previous solver settings against the current ones,
side by side in one run (interleaved, median of N).

Old: MUMPS with its default permuting scaling (MC64) and scaling, ∇f by CasADi's AD of the
whole objective. New: neither MUMPS scaling, ∇f from the nodes' own objective gradients.

Run: ``python benchmarks/bench_nlp.py [--runs N] [--study studies/cedra_energy.yaml]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rover_opt.optimize import problem as P  # noqa: E402
from rover_opt.study import load_study, prepare  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OLD = {"ipopt.mu_strategy": "adaptive", "ipopt.acceptable_iter": 0}
NEW = dict(P.IPOPT_OPTIONS)


def once(study_path: Path, options: dict, grad_f: bool) -> dict:
    P.IPOPT_OPTIONS, P.SUPPLY_GRAD_F = options, grad_f
    t0 = time.perf_counter()
    study, rover, terrain = load_study(study_path)
    prep = prepare(study, rover, terrain)
    res = prep.problem.solve(study.weights, tol=study.tol, max_iter=study.max_iter)
    wall = time.perf_counter() - t0
    S, _ = prep.problem._solver(study.tol, study.max_iter, 0, False)
    st = S.stats()
    callbacks = sum(v for k, v in st.items() if k.startswith("t_wall_nlp_"))
    return {"wall": wall, "status": res.status, "iterations": res.stats["iterations"],
            "solve": res.stats["solve_seconds"], "callbacks": callbacks,
            "energy": res.objectives["energy"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--study", type=Path, default=ROOT / "studies" / "cedra_energy.yaml")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    out: dict[str, list[dict]] = {"old": [], "new": []}
    try:
        for _ in range(args.runs):
            out["old"].append(once(args.study, OLD, False))
            out["new"].append(once(args.study, NEW, True))
    finally:
        P.IPOPT_OPTIONS, P.SUPPLY_GRAD_F = NEW, True
    for k, rs in out.items():
        med = {m: statistics.median(r[m] for r in rs) for m in ("wall", "solve", "callbacks")}
        walls = ", ".join(f"{r['wall']:.2f}" for r in rs)
        print(f"{k}: {rs[0]['status']}, {rs[0]['iterations']} iterations, energy at the nodes "
              f"{rs[0]['energy']:.6f} J; build + solve {med['wall']:.2f} s (median of "
              f"{len(rs)}: {walls}), Ipopt {med['solve']:.2f}"
              f" s of which callbacks {med['callbacks']:.2f} s "
              f"({100 * med['callbacks'] / med['solve']:.0f} %)")
    ratio = (statistics.median(r["wall"] for r in out["old"])
             / statistics.median(r["wall"] for r in out["new"]))
    print(f"speed-up of build + solve: {ratio:.2f}× (goal ≥ 2×)")


if __name__ == "__main__":
    main()
