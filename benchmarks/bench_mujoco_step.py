"""Issue 26: the MuJoCo validation on a sharp step, where both sides now model the same wheel.

Drives in MuJoCo, at 0.2 m/s with the traction QP's torques fed forward: the reference CEDRA and
the ``cedra_course`` design (``studies/cedra_course.yaml``, solved here) on ``configs/step.yaml``,
and the reference on the bump (``configs/bump.yaml``); and for comparison the reference on the
step with the exported ground's boxes as the contact (``contact='ground'``) instead of one
contact plane per wheel. One row per run: |ΔN| per physical wheel in % of the weight (median,
p90, p99, max), slip (max, p99), the largest speed error and that outside 0.1 s of every
wheel's first contact with a feature, and the MuJoCo drive's wall time.
Goal: p90 ≤ 3 % on the step for both designs, speed within 0.05 m/s outside the contact
windows; the bump keeps p90 ≤ 2 %, slip p99 ≤ 5 mm/s.

Run: ``python benchmarks/bench_mujoco_step.py [--speed 0.2] [--csv F]``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rover_opt import RoverModel, load_rover, load_terrain  # noqa: E402
from rover_opt.design.study import run_study  # noqa: E402
from rover_opt.export.mujoco_run import validate_mujoco  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=0.2)
    ap.add_argument("--csv", help="also write the table here")
    a = ap.parse_args()
    print(machine())
    step, bump = (load_terrain(ROOT / "configs" / f) for f in ("step.yaml", "bump.yaml"))
    rows = []
    head = (f"{'design':12s} {'terrain':6s} {'contact':7s} {'med%':>6s} {'p90%':>6s} "
            f"{'p99%':>6s} {'max%':>6s} {'slip':>6s} {'slip99':>6s} {'du max':>7s} "
            f"{'du out':>7s} {'mj s':>6s}")
    with tempfile.TemporaryDirectory() as tmp:
        res = run_study(ROOT / "studies" / "cedra_course.yaml", out=Path(tmp) / "study",
                        progress=False)
        print(f"cedra_course study: {res.status}")
        ref = load_rover(ROOT / "configs" / "cedra.yaml")
        course = load_rover(Path(tmp) / "study" / "design.yaml")
        cases = [("reference", ref, step, "planes"), ("cedra_course", course, step, "planes"),
                 ("reference", ref, bump, "planes"), ("reference", ref, step, "ground")]
        print(head)
        for name, rover, terrain, contact in cases:
            s = validate_mujoco(RoverModel(rover, terrain), speed=a.speed,
                                contact=contact).summary
            e = s["normal_force_error_pct_of_weight"]
            row = {"design": name, "terrain": terrain.name, "contact": contact,
                   **{f"dN_{k}_pct": v for k, v in e.items()},
                   "slip_max_mm_s": 1e3 * s["max_slip_speed_m_s"],
                   "slip_p99_mm_s": 1e3 * s["slip_speed_p99_m_s"],
                   "speed_error_max_m_s": s["speed_error_max_m_s"],
                   "speed_error_outside_contacts_m_s": s["speed_error_outside_contacts_max_m_s"],
                   "mujoco_s": s["wall_seconds"], "reached_end": s["reached_end"]}
            rows.append(row)
            print(f"{name:12s} {terrain.name:6s} {contact:7s} {e['median']:6.3f} "
                  f"{e['p90']:6.3f} {e['p99']:6.3f} {e['max']:6.2f} "
                  f"{row['slip_max_mm_s']:6.2f} {row['slip_p99_mm_s']:6.2f} "
                  f"{row['speed_error_max_m_s']:7.4f} "
                  f"{row['speed_error_outside_contacts_m_s']:7.4f} {row['mujoco_s']:6.1f}",
                  flush=True)
    if a.csv:
        import pandas as pd
        pd.DataFrame(rows).to_csv(a.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
