"""Issue 3 speed target: the 16-variable energy study at 100 route nodes reaches Ipopt's
Solve_Succeeded in ≤ 10 s wall, problem build included (median of 5 runs); beside it a
black-box baseline, CMA-ES (``pip install .[baseline]``) through the simulator on the same
objective, which the NLP must match or beat at least 20× faster.

Both designs are scored by one function: the simulator's energy over the same 100 states
(assembly by Newton, traction QP torques), with any violated limit a penalty (the
friction-needed metric, which no score uses, is skipped).

Run: ``python benchmarks/bench_design.py [--budget SECONDS] [--runs N]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rover_opt.core.errors import RoverOptError  # noqa: E402
from rover_opt.design.study import load_study, prepare  # noqa: E402
from rover_opt.design.verify import evaluate_design  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "cedra_energy.yaml"


def solve_once() -> tuple[float, object, object, object]:
    t0 = time.perf_counter()
    study, rover, terrain = load_study(STUDY)
    prep = prepare(study, rover, terrain)  # model, route and NLP exactly as `rover-opt study`
    res = prep.problem.solve(study.weights, tol=study.tol, max_iter=study.max_iter)
    return time.perf_counter() - t0, res, study, prep


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=600.0, help="CMA-ES wall budget, s")
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    times, res = [], None
    for _ in range(args.runs):
        t, res, study, prep = solve_once()
        assert res.status == "Solve_Succeeded", res.status
        times.append(t)
    t_nlp = float(np.median(times))
    names = [v.name for v in study.variables]
    lo = np.array([v.lower for v in study.variables])
    hi = np.array([v.upper for v in study.variables])
    x0 = np.array([v.initial for v in study.variables])
    model, span = prep.model, prep.span
    c_start = model.kin.assemble(span[0], model.theta0)
    penalty_base = 100.0

    def score(values: np.ndarray) -> float:
        th = model.theta(**dict(zip(names, values, strict=True)))
        try:
            # μ_req is only reported, never scored: skipping it keeps the baseline as fast
            # as the simulator allows (it was 85 % of an evaluation).
            m, _, _ = evaluate_design(model, th, study.speed, span, study.nodes, study.limits,
                                      checks=prep.problem.checks, c0=c_start,
                                      friction_needed=False)
        except (RoverOptError, np.linalg.LinAlgError):
            return penalty_base * 2
        return m.energy_J + (penalty_base + len(m.violations) if not m.feasible else 0.0)

    f_nlp = score(np.array([res.design[n] for n in names]))
    f_init = score(x0)
    print(f"machine: {machine()}")
    print(f"NLP: {res.stats['n_variables']} variables, {res.stats['n_constraints']} constraints,"
          f" {res.stats['iterations']} iterations; median wall {t_nlp:.2f} s over {args.runs} "
          f"runs (build + solve; runs: {', '.join(f'{t:.2f}' for t in times)})")
    print(f"simulator energy over the 100 states: initial {f_init:.4f} J, NLP optimum "
          f"{f_nlp:.4f} J")
    try:
        import cma
    except ImportError:
        print("CMA-ES baseline skipped: pip install '.[baseline]'")
        return
    scale = (hi - lo) / 4
    es = cma.CMAEvolutionStrategy(((x0 - lo) / scale).tolist(), 0.5,
                                  {"bounds": [0, 4], "verbose": -9, "seed": 1,
                                   "tolfun": 1e-9, "tolx": 1e-9})
    t0 = time.perf_counter()
    best, n_eval, t_reach = np.inf, 0, None
    while not es.stop() and time.perf_counter() - t0 < args.budget:
        X = es.ask()
        F = [score(lo + np.asarray(x) * scale) for x in X]
        n_eval += len(F)
        es.tell(X, F)
        if min(F) < best:
            best = min(F)
        if t_reach is None and best <= f_nlp:
            t_reach = time.perf_counter() - t0
            break
    t_cma = time.perf_counter() - t0
    print(f"CMA-ES: {n_eval} simulator evaluations in {t_cma:.0f} s, best {best:.4f} J "
          f"({'reached' if t_reach else 'did not reach'} the NLP's {f_nlp:.4f} J)")
    ratio = (t_reach if t_reach else t_cma) / t_nlp
    print(f"speed-up of the NLP: {'' if t_reach else '> '}{ratio:.0f}x (issue 3's target >= 20x, "
          f"issue 12's >= 100x)")


if __name__ == "__main__":
    main()
