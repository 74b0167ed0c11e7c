"""Issue 27 goal 2: ``climb`` at least 5× faster for CEDRA, the rocker-bogie and a rover of
one's own (the six-wheeler, shipped as a description only).

The old path is the code of a commit (default ``6b5afb8``, before issue 27: μ_req state by
state, the kernels of every step height compiled, the equal-torque bisection started afresh),
checked out into a temporary git worktree; the new one is this tree. Each climb runs in a
fresh interpreter (``python -c``: the import included, as a user's ``rover-opt climb``),
old and new alternated run by run, median of ``--runs``. Both share the kernel cache, so after
the first old run the old path loads its step heights' kernels instead of compiling them
(``--cold``: an empty cache for every old run, which then compiles every height as a user's
first climb of a new rover did). Each new bracket (highest step crossed, lowest not) must
agree with the old height to within the tolerance.

Run: ``python benchmarks/bench_climb.py [--runs 3] [--old-commit REV] [--cold]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROVERS = ("cedra", "rocker_bogie", "six_wheeler")
SCRIPT = """
import json, sys
from rover_opt import load_rover
from rover_opt.analysis.climb import climb_height
r = climb_height(load_rover(sys.argv[1]), tol=float(sys.argv[2]))
print(json.dumps({"h": r.height_m, "n": len(r.evaluations),
                  "bracket": getattr(r, "bracket", None)}))
"""


def run(tree: Path, rover: str, tol: float, env: dict) -> tuple[float, dict]:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", SCRIPT, str(ROOT / "configs" / f"{rover}.yaml"),
                        str(tol)], cwd=tree, env={**env, "PYTHONPATH": str(tree)},
                       capture_output=True, text=True, check=True)
    return time.perf_counter() - t0, json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--tol", type=float, default=1e-3)
    ap.add_argument("--old-commit", default="6b5afb8")
    ap.add_argument("--cold", action="store_true", help="an empty kernel cache per old run")
    args = ap.parse_args()
    print(f"machine: {machine()}; old: {args.old_commit}{' (cold cache)' if args.cold else ''}")
    print(f"{'rover':<14}{'old s':>8}{'new s':>8}{'ratio':>7}{'steps old':>10}{'new':>5}"
          "   old height → new bracket (optimal; equal), m")
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = Path(tmp) / "old"
        subprocess.run(["git", "worktree", "add", "--detach", "-q", str(old_tree),
                        args.old_commit], cwd=ROOT, check=True)
        try:
            ratios = []
            for rover in ROVERS:
                to, tn = [], []
                for k in range(args.runs):
                    env = dict(os.environ)
                    if args.cold:
                        env["ROVER_OPT_CACHE"] = str(Path(tmp) / f"cache-{rover}-{k}")
                    t, old = run(old_tree, rover, args.tol, env)
                    to.append(t)
                    t, new = run(ROOT, rover, args.tol, dict(os.environ))
                    tn.append(t)
                o, n = statistics.median(to), statistics.median(tn)
                for m in ("optimal", "equal"):
                    lo, hi = new["bracket"][m]
                    if not lo - args.tol - 1e-12 <= old["h"][m] <= hi + 1e-12:
                        raise SystemExit(f"{rover} {m}: old height {old['h'][m]} disagrees "
                                         f"with the new bracket {lo}, {hi}")
                ratios.append(o / n)
                brk = "; ".join(f"{old['h'][m]:.4f} → [{new['bracket'][m][0]:.4f}, "
                                f"{new['bracket'][m][1]:.4f}]" for m in ("optimal", "equal"))
                print(f"{rover:<14}{o:>8.2f}{n:>8.2f}{o / n:>7.1f}{old['n']:>10}{new['n']:>5}"
                      f"   {brk}", flush=True)
            print(f"least ratio {min(ratios):.1f} (goal ≥ 5)")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old_tree)], cwd=ROOT)


if __name__ == "__main__":
    main()
