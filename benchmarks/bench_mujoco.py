"""Issue 11: how far the planar model holds in MuJoCo, and how much faster it is.

Drives the reference CEDRA and its energy-optimal design (``studies/cedra_energy.yaml``,
solved here) over the bump in MuJoCo with the planar torques fed forward, at several speeds and
MuJoCo friction coefficients, and prints one row per run: the normal-force differences
(% of the weight), slip, pitch and closure errors, the MuJoCo drive's wall time against the
planar inverse run of the same crossing (their ratio), and whether the planar QP was feasible.
Target of the reference run (0.2 m/s, QP torques): p90 ≤ 2 %, slip ≤ 5 mm/s, ≤ 60 s.

Run: ``python benchmarks/bench_mujoco.py [--speeds 0.1 0.2 0.4] [--mus 0.8 0.6] [--csv F]``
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
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.1, 0.2, 0.4])
    ap.add_argument("--mus", type=float, nargs="+", default=[0.8, 0.6],
                    help="MuJoCo friction coefficients (the planar μ is the rover's, 0.6)")
    ap.add_argument("--torques", nargs="+", default=["qp", "equal"])
    ap.add_argument("--csv", help="also write the table here")
    a = ap.parse_args()
    print(machine())
    terrain = load_terrain(ROOT / "configs" / "bump.yaml")
    designs = {"reference": ROOT / "configs" / "cedra.yaml"}
    with tempfile.TemporaryDirectory() as tmp:
        res = run_study(ROOT / "studies" / "cedra_energy.yaml", out=Path(tmp) / "study",
                        progress=False)
        print(f"energy study: {res.status}")
        designs["energy optimum"] = Path(tmp) / "study" / "design.yaml"
        rows = []
        head = (f"{'design':15s} {'u':>5s} {'tau':>5s} {'mu_mj':>5s} {'med%':>6s} {'p90%':>6s} "
                f"{'p99%':>6s} {'max%':>6s} {'slip':>6s} {'slip99':>6s} {'pitch°':>6s} "
                f"{'clos mm':>7s} {'mj s':>6s} {'pl s':>6s} {'ratio':>6s} {'qp ok':>5s}")
        print(head)
        for name, path in designs.items():
            model = RoverModel(load_rover(path), terrain)
            for u in a.speeds:
                for tq in a.torques:
                    for mu in a.mus:
                        if tq == "equal" and mu != a.mus[0]:
                            continue
                        s = validate_mujoco(model, speed=u, torques=tq, mu=mu).summary
                        e = s["normal_force_error_pct_of_weight"]
                        row = {"design": name, "speed": u, "torques": tq, "mu_mujoco": mu,
                               **{f"dN_{k}_pct": v for k, v in e.items()},
                               "slip_max_mm_s": 1e3 * s["max_slip_speed_m_s"],
                               "slip_p99_mm_s": 1e3 * s["slip_speed_p99_m_s"],
                               "pitch_err_deg": s["pitch_error_max_deg"],
                               "closure_mm": 1e3 * s["closure_error_max_m"],
                               "mujoco_s": s["wall_seconds"], "planar_s": s["planar_seconds"],
                               "planar_feasible": s["planar_qp_feasible_everywhere"],
                               "reached_end": s["reached_end"]}
                        rows.append(row)
                        print(f"{name:15s} {u:5.2f} {tq:>5s} {mu:5.2f} {e['median']:6.2f} "
                              f"{e['p90']:6.2f} {e['p99']:6.2f} {e['max']:6.1f} "
                              f"{row['slip_max_mm_s']:6.1f} {row['slip_p99_mm_s']:6.1f} "
                              f"{row['pitch_err_deg']:6.2f} {row['closure_mm']:7.2f} "
                              f"{row['mujoco_s']:6.1f} {row['planar_s']:6.1f} "
                              f"{row['mujoco_s'] / row['planar_s']:6.1f} "
                              f"{str(row['planar_feasible']):>5s}", flush=True)
    if a.csv:
        import pandas as pd
        pd.DataFrame(rows).to_csv(a.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
