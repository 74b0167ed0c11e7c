"""Issue 23: design on soft soil. Two parts.

1. Speed (the target: solving ``cedra_sand`` takes at most 3× what ``cedra_energy`` takes):
   both studies' NLPs built once (compiled callbacks), then solved ``--runs`` times each from
   their start, interleaved, median wall per solve side by side, with iterations and sizes.
   The sand study's NLP carries every wheel's slip and entry angle at every node, the
   soil's load and pull rows (a fixed-grid Wong–Reece quadrature each) and its torques.

2. The README's answers (``--answers``; a few minutes), each design re-run on the sand bump
   with §18.2's controller at the study's verification states:
   - the hard-ground energy optimum (``cedra_energy``) on sand against the sand optimum;
   - what the sand design changes: each wheel's largest load (load sharing), the deepest rut,
     the largest slip, the least drawbar-pull margin;
   - the sand study with every box doubled (are its bounds physical?);
   - each topology's own sand optimum (its energy study moved onto the sand bump).

Run: ``python benchmarks/bench_sand.py [--runs N] [--answers]`` (``--runs 0``: answers only)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_built import _doubled  # noqa: E402
from common import solve_studies  # noqa: E402

from rover_opt.analysis.soil import soil_profile  # noqa: E402
from rover_opt.design.study import load_study, run_study  # noqa: E402
from rover_opt.design.study.pipeline import study_route  # noqa: E402
from rover_opt.rover.dynamics import RoverModel  # noqa: E402
from rover_opt.rover.soil_traction import soil_wheel  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
SAND = ROOT / "configs" / "sand_bump.yaml"


def speed(runs: int) -> None:
    med = solve_studies({n: STUDIES / f"{n}.yaml" for n in ("cedra_energy", "cedra_sand")}, runs)
    ratio = med["cedra_sand"] / med["cedra_energy"]
    print(f"solve time, sand / hard ground: {ratio:.2f}x (target <= 3x)")


def on_sand(study: Path, design: dict[str, float]) -> dict[str, float]:
    """A design across the sand bump at its study's speed, over the study's route (the same
    span for every design of one rover: a longer rover's own route would be longer, and on
    sand the energy grows with the distance), at 300 states: the controller on soil's lost
    energy, each wheel's largest load, rut, slip and margin."""
    st, rover, _ = load_study(study)
    _, _, sand = load_study(STUDIES / "cedra_sand.yaml")
    _, _, span = study_route(st, rover, sand)
    model = RoverModel(rover, sand)
    theta = model.theta(**{k: v for k, v in design.items() if k in rover.parameters})
    xs = np.linspace(span[0], span[1], 300)
    C = model.kin.march(xs, theta)
    prof = soil_profile(model, soil_wheel(model, theta), lambda x: sand.soil, st.speed,
                        max_slip=rover.ground.max_slip, theta=theta, states=(xs, C),
                        modes=("optimal",))
    d = prof.by_mode["optimal"]
    loss = float(np.dot(prof.dt, d["loss_W"])) if d["success"].all() else np.inf
    return {"energy_J": loss, "per_m": loss / float(xs[-1] - xs[0]),  # per m of x_ref
            "loads_N": np.nanmax(d["N"] / model.counts, axis=0),
            "sinkage_mm": 1e3 * np.nanmax(d["sinkage_m"]), "slip": np.nanmax(np.abs(d["slip"])),
            "margin": np.nanmin(d["margin"]), "wheels": model.rover.wheel_names}


def _line(name: str, r: dict) -> str:
    loads = ", ".join(f"{w} {v:.1f}" for w, v in zip(r["wheels"], r["loads_N"], strict=True))
    return (f"{name:>38}: lost energy {r['energy_J']:.2f} J ({r['per_m']:.2f} J/m), "
            f"rut {r['sinkage_mm']:.2f} mm, "
            f"slip {r['slip']:.3f}, margin {r['margin']:.4f}; largest loads (N) {loads}")


def _report(name: str, s: dict) -> None:
    ds = s.get("design_sensitivity") or {}
    at = [f"{k} ({v['at']})" for k, v in ds.get("parameters", {}).items() if v["at"] != "interior"]
    print(f"{name}: {s['status']}, {s['iterations']} iterations; {len(at)} of "
          f"{len(s['design'])} on bounds: {', '.join(at)}")
    print("   binding:", "; ".join(s["binding_constraints"][:10]))


def _on_sand(name: str, tmp: Path) -> Path:
    """A shipped energy study moved onto the sand bump (the same box and constraints)."""
    raw = yaml.safe_load((STUDIES / f"{name}.yaml").read_text())
    raw.update(name=f"{name}_sand", terrain=str(SAND), rover=str((STUDIES / raw["rover"])
                                                                  .resolve()))
    raw.pop("terrains", None)
    path = tmp / f"{name}_sand.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def answers(tmp: Path) -> None:
    out = {}
    for name in ("cedra_energy", "cedra_sand"):
        out[name] = run_study(STUDIES / f"{name}.yaml", out=tmp / name,
                              progress=False).summary.to_dict()
    _report("cedra_sand", out["cedra_sand"])
    cedra = STUDIES / "cedra_sand.yaml"
    rows = {"reference CEDRA": on_sand(cedra, {}),
            "hard-ground energy optimum": on_sand(cedra, out["cedra_energy"]["design"]),
            "sand energy optimum": on_sand(cedra, out["cedra_sand"]["design"])}
    w = run_study(_doubled("cedra_sand", tmp), out=tmp / "wide", progress=False)
    _report("cedra_sand, every box doubled", w.summary.to_dict())
    rows["sand optimum, boxes doubled"] = on_sand(cedra, w.summary.to_dict()["design"])
    for k, r in rows.items():
        print(_line(k, r))
    ref = rows["sand energy optimum"]["energy_J"]
    print(f"hard-ground optimum on sand: "
          f"{(rows['hard-ground energy optimum']['energy_J'] / ref - 1) * 100:+.1f} % energy "
          "against the sand optimum")
    for name in ("rocker_bogie_energy", "six_wheeler_energy"):
        s = run_study(_on_sand(name, tmp), out=tmp / name, progress=False).summary.to_dict()
        _report(f"{name} on sand", s)
        print(_line(f"{name} sand optimum", on_sand(STUDIES / f"{name}.yaml", s["design"])))
        print(_line(f"{name} reference", on_sand(STUDIES / f"{name}.yaml", {})))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--answers", action="store_true")
    args = ap.parse_args()
    if args.runs > 0:  # --runs 0: the answers alone
        speed(args.runs)
    if args.answers:
        with tempfile.TemporaryDirectory() as tmp:
            answers(Path(tmp))


if __name__ == "__main__":
    main()
