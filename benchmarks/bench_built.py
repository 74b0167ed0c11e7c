"""Issue 22: what a design costs. Two parts.

1. Speed (the target: solving ``cedra_built`` takes at most 1.5× what ``cedra_energy`` takes):
   both studies' NLPs built once, then solved ``--runs`` times each from their start,
   interleaved, median wall per solve side by side, with iterations and problem sizes. The
   built study's NLP carries the battery's energy with its braking shares, the mass row and
   the spring part's rows at every node, and pin forces with stress rows for the sections
   near their limit (none in this study).

2. The answers of the README (``--answers``; several minutes): the built study solved and
   verified (`rover-opt study` does the same), how many parameters sit on their box bounds;
   the same with every box doubled about the reference design; the free speed profile on the
   built rover against the massless one; and the massless energy optimum (``cedra_energy``)
   re-run on the built rover: its mass, spring, stresses and battery energy.

Run: ``python benchmarks/bench_built.py [--runs N] [--answers]``
"""

from __future__ import annotations

import argparse
import copy
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import solve_studies  # noqa: E402

from rover_opt import load_rover  # noqa: E402
from rover_opt.design.study import load_study, prepare, run_study  # noqa: E402
from rover_opt.design.verify import evaluate_design  # noqa: E402
from rover_opt.rover.dynamics import RoverModel  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"


def speed(runs: int) -> None:
    med = solve_studies({n: STUDIES / f"{n}.yaml" for n in ("cedra_energy", "cedra_built")}, runs)
    ratio = med["cedra_built"] / med["cedra_energy"]
    print(f"solve time, built / massless: {ratio:.2f}x (target <= 1.5x)")


def _bounds(summary: dict) -> list[str]:
    ds = summary.get("design_sensitivity") or {}
    return [f"{k} ({v['at']})" for k, v in ds.get("parameters", {}).items()
            if v["at"] != "interior"]


def _report(name: str, s: dict) -> None:
    o = s["optimized"]
    b = _bounds(s)
    print(f"{name}: {s['status']}; battery {o['battery_energy_J']:.2f} J, copper "
          f"{o['energy_J']:.3f} J, mass {o['mass_kg']:.3f} kg, structural margin "
          f"{o['structural_margin']:.3f}; {len(b)} of {len(s['design'])} on bounds: "
          f"{', '.join(b)}")
    print("   binding:", "; ".join(s["binding_constraints"][:12]))
    if s["verification_violations"]:
        print("   re-run violations:", "; ".join(s["verification_violations"][:5]))


def _speed_range(s: dict) -> str:
    prof = s.get("speed_profile") or {}
    if "speed_min_m_s" not in prof:
        return "no verified profile"
    c = prof["constant_speed_same_time"]
    return (f"u from {prof['speed_min_m_s']:.3f} to {prof['speed_max_m_s']:.3f} m/s; at the "
            f"constant speed of the same time: battery {c['battery_energy_J']:.2f} J, copper "
            f"{c['energy_J']:.3f} J")


def _doubled(name: str, tmp: Path) -> Path:
    """A copy of a study with every box twice as wide about the rover's reference value."""
    raw = yaml.safe_load((STUDIES / f"{name}.yaml").read_text())
    rover = load_rover(STUDIES / raw["rover"])
    wide = copy.deepcopy(raw)
    for k, b in wide["design"].items():
        ref = rover.parameters[k]
        half = (b["upper"] - b["lower"]) / 2
        mid = ref if b["lower"] <= ref <= b["upper"] else 0.5 * (b["lower"] + b["upper"])
        lo, hi = mid - 2 * half, mid + 2 * half
        if k in rover.positive or k == "k":
            lo = max(lo, 0.05 * ref)
        b.update(lower=float(lo), upper=float(hi))
    wide["name"] = f"{name}_wide"
    wide["rover"] = str((STUDIES / raw["rover"]).resolve())
    wide["terrain"] = str((STUDIES / raw["terrain"]).resolve())
    path = tmp / f"{name}_wide.yaml"
    path.write_text(yaml.safe_dump(wide, sort_keys=False))
    return path


def answers(tmp: Path) -> None:
    out = {}
    for name in ("cedra_energy", "cedra_built", "cedra_energy_free_speed",
                 "cedra_built_free_speed"):
        r = run_study(STUDIES / f"{name}.yaml", out=tmp / name, progress=False)
        out[name] = r.summary.to_dict()
    _report("cedra_built", out["cedra_built"])
    _report("cedra_energy (massless)", out["cedra_energy"])

    # Every box doubled about the reference value (the ±30 % boxes become ±60 %).
    for name in ("cedra_energy", "cedra_built"):
        w = run_study(_doubled(name, tmp), out=tmp / f"{name}_wide", progress=False)
        _report(f"{name}, every box doubled", w.summary.to_dict())

    for name in ("cedra_energy_free_speed", "cedra_built_free_speed"):
        s = out[name]
        print(f"{name}: {s['status']}; {_speed_range(s)}; copper {s['optimized']['energy_J']:.3f}"
              f" J, battery {s['optimized']['battery_energy_J']:.2f} J")

    # The massless energy optimum, built: its lengths on the built rover, measured against
    # the built study's limits.
    st, rover_b, terrain = load_study(STUDIES / "cedra_built.yaml")
    prep = prepare(st, rover_b, terrain)
    model = RoverModel(rover_b, terrain)
    design = out["cedra_energy"]["design"]
    theta = model.theta(**{k: v for k, v in design.items() if k in rover_b.parameters})
    met, _, _ = evaluate_design(model, theta, st.speed, prep.span, st.nodes * st.verify_factor,
                                st.limits, checks=prep.problem.checks)
    print(f"cedra_energy's optimum built: battery {met.battery_energy_J:.2f} J, copper "
          f"{met.energy_J:.3f} J, mass {met.mass_kg:.3f} kg, structural margin "
          f"{met.structural_margin:.3f}, feasible {met.feasible}")
    for v in met.violations[:6]:
        print("   ", v)
    ref = out["cedra_built"]["optimized"]
    print(f"   against the built optimum: battery {ref['battery_energy_J']:.2f} J "
          f"({(met.battery_energy_J / ref['battery_energy_J'] - 1) * 100:+.1f} %)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--answers", action="store_true")
    args = ap.parse_args()
    speed(args.runs)
    if args.answers:
        with tempfile.TemporaryDirectory() as tmp:
            answers(Path(tmp))
    np.set_printoptions(precision=4)


if __name__ == "__main__":
    main()
