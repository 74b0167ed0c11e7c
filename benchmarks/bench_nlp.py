"""Issue 12, the design NLP: where a solve of the energy study at 100 nodes spends its time, and
the energy study build + solve on the path of the issue's start against today's, side by side
in one run (interleaved, median of N).

old
    The original transcription (the virtual-normal rates Gn as unknowns,
    ``FORMULATION = "rates"``), MUMPS with its default permuting scaling (MC64), scaling and
    ordering, ∇f by CasADi's AD of the whole objective, callbacks in CasADi's virtual machine.
new
    The closure multipliers λ instead of Gn (docs/model.md §8.8), MUMPS without its scalings and
    with the AMD ordering, ∇f from the nodes' own gradients; callbacks in the virtual machine
    (what a single study runs when nothing is cached).
new, compiled
    The same with the per-node derivative functions as compiled C loaded from the cache (what
    a rerun or a sweep's later points run); the one-time compile is timed separately.

Run: ``python benchmarks/bench_nlp.py [--runs N] [--study studies/cedra_energy.yaml]``
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rover_opt.design.nlp import ipopt as I  # noqa: E402
from rover_opt.design.nlp import transcription as T  # noqa: E402
from rover_opt.design.study import load_study, prepare  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OLD = {"ipopt.mu_strategy": "adaptive", "ipopt.acceptable_iter": 0}
NEW = dict(I.IPOPT_OPTIONS)
PATHS = {"old": ("rates", OLD, False, False), "new": ("multipliers", NEW, True, False),
         "new, compiled": ("multipliers", NEW, True, True)}


def once(study_path: Path, path: str) -> dict:
    formulation, options, grad_f, compiled = PATHS[path]
    T.FORMULATION, I.IPOPT_OPTIONS, I.SUPPLY_GRAD_F = formulation, options, grad_f
    t0 = time.perf_counter()
    study, rover, terrain = load_study(study_path)
    study = dataclasses.replace(study, compile=compiled)
    prep = prepare(study, rover, terrain)
    res = prep.problem.solve(study.weights, tol=study.tol, max_iter=study.max_iter)
    wall = time.perf_counter() - t0
    S, _ = prep.problem._solver(study.tol, study.max_iter, 0, False)
    st = S.stats()
    callbacks = sum(v for k, v in st.items() if k.startswith("t_wall_nlp_"))
    return {"wall": wall, "status": res.status, "iterations": res.stats["iterations"],
            "solve": res.stats["solve_seconds"], "callbacks": callbacks,
            "energy": res.objectives["energy"], "n": res.stats["n_variables"],
            "m": res.stats["n_constraints"], "compiled": res.stats["compiled_callbacks"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--study", type=Path, default=ROOT / "studies" / "cedra_energy.yaml")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    saved = T.FORMULATION, I.IPOPT_OPTIONS, I.SUPPLY_GRAD_F
    out: dict[str, list[dict]] = {k: [] for k in PATHS}
    with tempfile.TemporaryDirectory() as cache:
        os.environ["ROVER_OPT_CACHE"] = cache  # a cold cache: the compile is measured
        try:
            first = once(args.study, "new, compiled")["wall"]
            for _ in range(args.runs):
                for k in PATHS:
                    out[k].append(once(args.study, k))
        finally:
            T.FORMULATION, I.IPOPT_OPTIONS, I.SUPPLY_GRAD_F = saved
    for k, rs in out.items():
        med = {m: statistics.median(r[m] for r in rs) for m in ("wall", "solve", "callbacks")}
        walls = ", ".join(f"{r['wall']:.2f}" for r in rs)
        r0 = rs[0]
        print(f"{k}: {r0['status']}, {r0['n']} variables, {r0['m']} rows, {r0['iterations']} "
              f"iterations, energy at the nodes {r0['energy']:.6f} J; build + solve "
              f"{med['wall']:.2f} s (median of {len(rs)}: {walls}), Ipopt {med['solve']:.2f} s "
              f"of which callbacks {med['callbacks']:.2f} s "
              f"({100 * med['callbacks'] / med['solve']:.0f} %)"
              + ("" if r0["compiled"] == (k == "new, compiled") else " [compiled mismatch]"))
    warm = statistics.median(r["wall"] for r in out["new, compiled"])
    print(f"the first compiled run, compiling included: {first:.2f} s (the compile ≈ "
          f"{first - warm:.1f} s, once per study content)")
    old = statistics.median(r["wall"] for r in out["old"])
    for k in ("new", "new, compiled"):
        ratio = old / statistics.median(r["wall"] for r in out[k])
        print(f"speed-up of build + solve, {k}: {ratio:.2f}× (goal ≥ 2×)")


if __name__ == "__main__":
    main()
