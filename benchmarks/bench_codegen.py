"""Issue 12 targets: the compiled traction controller per call against the Python controller
per state (assemble warm-started + evaluate + TractionController.solve) along CEDRA's
reference crossing of the bump at its drive speed (1 mm spacing); goal ≥ 100× and a worst
call ≤ 20 µs.

Side by side in one run: ``old`` is rover_opt/codegen.py as committed at ``OLD_COMMIT`` (every
state through qrqp), ``new`` the working tree's (verified closed forms first, qrqp only where
they do not hold; NOTES_qp.md). Both harnesses are timed in alternation (5 rounds of 5 passes
over the route each), so machine load hits both alike; medians of the rounds' median, p99 and
p99.9, and the worst of all calls, are reported, and (less exposed to the OS's jitter) the
slowest state's fastest pass. Then both run CEDRA's full crossing at
0.5 m/s (899 states Python calls infeasible) and count the states where the QP failed.

Run: ``python benchmarks/bench_codegen.py`` (needs cc and git)
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine, median_time  # noqa: E402

import rover_opt  # noqa: E402
from rover_opt import RoverModel, load_rover, load_terrain  # noqa: E402
from rover_opt.export import codegen as new_cg  # noqa: E402
from rover_opt.export import controller, harness  # noqa: E402
from rover_opt.rover.traction import TractionController  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: The last commit before the closed forms (qrqp at every state).
OLD_COMMIT = "12fee99"


def old_codegen():
    """rover_opt/codegen.py at OLD_COMMIT, loaded as a module of this rover_opt package."""
    src = subprocess.run(["git", "show", f"{OLD_COMMIT}:rover_opt/codegen.py"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    # Its relative imports name the flat package of its day: today's modules of those names.
    for old, new in (("dynamics", "rover.dynamics"), ("traction", "rover.traction")):
        src = src.replace(f"from .{old} import", f"from rover_opt.{new} import")
    spec = importlib.util.spec_from_loader("rover_opt._codegen_old", loader=None)
    mod = importlib.util.module_from_spec(spec)
    mod.__package__ = "rover_opt"
    sys.modules[spec.name] = mod
    exec(compile(src, f"{OLD_COMMIT}:rover_opt/codegen.py", "exec"), mod.__dict__)
    return mod


def main() -> None:
    model = RoverModel(load_rover(ROOT / "configs/cedra.yaml"),
                       load_terrain(ROOT / "configs/bump.yaml"))
    th = model.theta0
    lo, hi = model.kin.route(th)
    n = int(round((hi - lo) / 1e-3)) + 1
    xs = np.linspace(lo, hi, n)
    u = model.rover.drive.speed
    ctl = TractionController(model)
    kin = model.kin

    def python_crossing() -> None:
        c = kin.assemble(xs[0], th)
        for i in range(n):
            if i:
                c = kin._advance(c, xs[i - 1], xs[i], th)
            ctl.solve(model.evaluate(c, th), u)

    t_py, _ = median_time(python_crossing, runs=3, warmup=0)
    py_us = t_py / n * 1e6
    versions = {"old": old_codegen(), "new": new_cg}
    rounds, passes = 5, 5
    with tempfile.TemporaryDirectory() as d:
        exes = {}
        for k, cg in versions.items():
            out = Path(d) / k
            cg.codegen_traction(model, out)
            # One timing harness for both (the old one printed no p99.9); its API, the
            # traction() call and the TRACTION_* names, is unchanged.
            (out / "harness.c").write_text(new_cg.HARNESS)
            exes[k], _ = harness.build_harness(out)  # the same compile line for both
        runs = {k: [] for k in versions}
        for _ in range(rounds):
            for k in versions:
                runs[k].append(harness.bench_harness(exes[k], n, passes))
        # Robustness: the full crossing at 0.5 m/s, every 1 mm state.
        st_fast = np.column_stack([xs, np.full(n, 0.5), np.zeros(n)])
        fails = {k: int(np.sum((harness.run_harness(exes[k], st_fast)[1]
                                & controller.BIT_SOLVER) != 0)) for k in versions}
    _, res = harness.python_reference(model, st_fast)
    n_inf = sum(not r.feasible for r in res)

    def stat(k: str, key: str) -> float:
        vals = [r[key] for r in runs[k] if key in r]
        return float(np.median(vals)) if vals else float("nan")

    print(f"machine: {machine()}  ({time.strftime('%Y-%m-%d')})")
    print(f"rover_opt: {Path(rover_opt.__file__).parent}; old = codegen.py at {OLD_COMMIT}")
    print(f"route: {n} states at 1 mm, {u:g} m/s, u̇ = 0; {rounds} rounds × {passes} passes "
          f"= {rounds * passes * n} calls per version, the versions alternating")
    print("| per call [µs] | Python | old C (qrqp) | new C (closed forms + qrqp) | "
          "ratio new | target |\n|---|---:|---:|---:|---:|---|")
    med = {k: stat(k, "median_us") for k in versions}
    print(f"| median | {py_us:.0f} | {med['old']:.1f} ({py_us / med['old']:.0f}×) | "
          f"{med['new']:.1f} | {py_us / med['new']:.0f}× | ≥ 100× |")
    for key, label in (("p99_us", "p99"), ("p999_us", "p99.9")):
        print(f"| {label} | | {stat('old', key):.1f} | {stat('new', key):.1f} | | ≤ 20 |")
    worst = {k: max(r["worst_us"] for r in runs[k]) for k in versions}
    print(f"| worst of all calls (OS jitter) | | {worst['old']:.1f} | {worst['new']:.1f} | | |")
    # Each state's fastest of its passes, the slowest state: the code's own worst case.
    wsm = {k: stat(k, "worst_state_min_us") for k in versions}
    wsi = {k: int(stat(k, "worst_state")) for k in versions}
    print(f"| slowest state, its fastest pass | | {wsm['old']:.1f} (state {wsi['old']}) | "
          f"{wsm['new']:.1f} (state {wsi['new']}) | | ≤ 20 |")
    print(f"QP failed (BIT_SOLVER) on CEDRA's crossing at 0.5 m/s ({n} states, {n_inf} "
          f"infeasible in Python): old {fails['old']}, new {fails['new']}")


if __name__ == "__main__":
    main()
