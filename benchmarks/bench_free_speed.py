"""Issue 13: what a free speed profile saves over constant speed, with the linkage fixed (the
reference CEDRA) and free (co-design), and what it costs: the free-profile study's wall time
beside the constant-speed study's (goal ≤ 3×), both run here in the same session.

Cases (full study settings, 100 nodes, verified on 1,000 states):
  constant      studies/cedra_energy.yaml (linkage free, 0.2 m/s)
  free          studies/cedra_energy_free_speed.yaml (linkage free, mean 0.2 m/s)
  fixed_free    the same with the linkage fixed at the reference design (only the profile free)
The reference design at constant speed is every study's `initial`.

Run: ``python benchmarks/bench_free_speed.py [--runs N] [--quick] [--keep DIR]`` (``--keep``: the
last run folders of each case are kept in DIR, e.g. for their speed_profile.png)
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rover_opt.design.study import run_study  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"


def fixed_linkage_study(folder: Path) -> Path:
    """The free-profile study with no link dimension free."""
    d = yaml.safe_load((STUDIES / "cedra_energy_free_speed.yaml").read_text())
    d.update(name="cedra_free_speed_fixed_linkage", design={},
             rover=str(ROOT / "configs" / "cedra.yaml"),
             terrain=str(ROOT / "configs" / "bump.yaml"))
    p = folder / "fixed.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def run(path: Path, out: Path, quick: bool) -> dict:
    res = run_study(path, out=out, force=True, quick=quick, progress=False)
    return res.summary.to_dict()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3, help="runs of the timed pair")
    ap.add_argument("--quick", action="store_true", help="the studies' quick settings")
    ap.add_argument("--keep", type=Path, help="keep the run folders here")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = args.keep if args.keep is not None else Path(tmp)
        tmp.mkdir(parents=True, exist_ok=True)
        walls: dict[str, list[float]] = {"constant": [], "free": []}
        last: dict[str, dict] = {}
        for k in range(args.runs):  # interleaved, so drift of the machine hits both alike
            for case, f in (("constant", "cedra_energy.yaml"),
                            ("free", "cedra_energy_free_speed.yaml")):
                s = run(STUDIES / f, tmp / f"{case}{k}", args.quick)
                walls[case].append(s["wall_seconds"])
                last[case] = s
        last["fixed_free"] = run(fixed_linkage_study(tmp), tmp / "fixed", args.quick)
    init = last["constant"]["initial"]
    rows = [("reference design, constant 0.2 m/s", "-", init["energy_J"],
             init["traversal_time_s"], None),
            ("reference design, free profile", last["fixed_free"]["status"],
             last["fixed_free"]["optimized"]["energy_J"],
             last["fixed_free"]["optimized"]["traversal_time_s"], None)]
    for case, label in (("constant", "optimized linkage, constant 0.2 m/s"),
                        ("free", "optimized linkage and profile")):
        s = last[case]
        rows.append((label, s["status"], s["optimized"]["energy_J"],
                     s["optimized"]["traversal_time_s"], statistics.median(walls[case])))
    print(f"{'case':40s} {'status':35s} {'energy J':>9s} {'time s':>7s} {'wall s':>7s}")
    for label, st, e, t, w in rows:
        print(f"{label:40s} {st:35s} {e:9.3f} {t:7.2f} {'' if w is None else f'{w:7.1f}'}")
    for case in ("fixed_free", "free"):
        sp = last[case]["speed_profile"]
        base = sp["constant_speed_same_time"]
        print(f"{case}: the same design at {sp['constant_speed_m_s']:.4f} m/s (same time "
              f"{last[case]['optimized']['traversal_time_s']:.2f} s): {base['energy_J']:.3f} J; "
              f"profile {sp['speed_min_m_s']:.3f}–{sp['speed_max_m_s']:.3f} m/s, |u̇| ≤ "
              f"{sp['accel_max_m_s2']:.3f} m/s²; tracking error max "
              f"{sp['tracking']['max_speed_error_m_s'] * 1e3:.2f} mm/s, events "
              f"{len(sp['tracking']['events'])}")
    e0, e1 = init["energy_J"], last["fixed_free"]["optimized"]["energy_J"]
    e2, e3 = last["constant"]["optimized"]["energy_J"], last["free"]["optimized"]["energy_J"]
    print(f"saving of a free profile, linkage fixed: {100 * (1 - e1 / e0):.1f} % "
          f"({e0:.3f} → {e1:.3f} J)")
    print(f"saving of a free profile, linkage free:  {100 * (1 - e3 / e2):.1f} % "
          f"({e2:.3f} → {e3:.3f} J)")
    print(f"co-design against the reference at constant speed: {100 * (1 - e3 / e0):.1f} %")
    wc, wf = statistics.median(walls["constant"]), statistics.median(walls["free"])
    print(f"wall (median of {args.runs}): constant {wc:.1f} s, free {wf:.1f} s, ratio "
          f"{wf / wc:.2f} (goal ≤ 3)  runs: {json.dumps(walls)}")


if __name__ == "__main__":
    main()
