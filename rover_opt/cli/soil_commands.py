"""The soft-soil commands: ``soil-wheel`` (one wheel) and the soil path of ``traverse`` (the
rover on soil), thin over :mod:`rover_opt.ground.wheel_soil` and :mod:`rover_opt.analysis.soil`."""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import math
import sys
from pathlib import Path

from rover_opt.cli.flags import PROG, route_states, top_speed
from rover_opt.core.errors import FlagError
from rover_opt.core.runs import RunOwner, atomic_write, staged_folder
from rover_opt.rover.dynamics import RoverModel

MAX_SLIPS = 200  # slips of one soil-wheel run
MAX_SOIL_STATES = 5000  # states of a crossing on soil (about 40 ms each)


def _slips(text: str) -> list[float]:
    """The comma-separated slips of --slip, each finite and in (−1, 1)."""
    items = [t.strip() for t in text.split(",")]
    if not 1 <= len(items) <= MAX_SLIPS:
        raise FlagError("--slip", f"give 1 to {MAX_SLIPS} slips, got {len(items)}")
    out = []
    for t in items:
        try:
            v = float(t)
        except ValueError:
            raise FlagError("--slip", f"must be numbers in (-1, 1) separated by commas, got "
                            f"{t[:40]!r}") from None
        if not (v == v and -1 < v < 1):  # NaN fails both
            raise FlagError("--slip", f"each slip must be a finite number in (-1, 1), got {t[:40]}")
        out.append(v + 0.0)
    return out


def _grousers(text: str | None) -> tuple[int, float] | None:
    """--grousers N,H as (count, height); the ranges are the library's (check_grousers)."""
    if text is None:
        return None
    parts = [t.strip() for t in text.split(",")]
    try:
        if len(parts) != 2:
            raise ValueError
        return int(parts[0]), float(parts[1])
    except ValueError:
        raise FlagError("--grousers", f"must be a whole count and a height in m, e.g. 12,0.01; "
                        f"got {text[:40]!r}") from None


def cmd_soil_wheel(args: argparse.Namespace) -> int:
    from rover_opt.ground.soil import load_soil
    from rover_opt.ground.wheel_soil import check_grousers, wheel_in_soil

    slips = _slips(args.slip)
    grousers = check_grousers(_grousers(args.grousers), args.radius)
    soil = load_soil(args.soil)
    rows = [wheel_in_soil(soil, args.radius, args.width, args.load, s, grousers).as_dict()
            for s in slips]
    if args.out is not None:
        owner = RunOwner("soil-wheel", soil.name or Path(args.soil).stem)
        with staged_folder(Path(args.out), owner, args.force) as tmp:
            csv = io.StringIO()
            csv.write(",".join(rows[0]) + "\n")
            csv.writelines(",".join(repr(v) for v in r.values()) + "\n" for r in rows)
            atomic_write(tmp / "soil_wheel.csv", csv.getvalue())
            _soil_wheel_figure(rows, f"{soil.name or args.soil}: R {args.radius:g} m, b "
                               f"{args.width:g} m, W {args.load:g} N", tmp / "soil_wheel.png")
        print(f"wrote {Path(args.out)}/ (soil_wheel.csv, soil_wheel.png)", file=sys.stderr)
    if args.json:
        print(json.dumps(rows, indent=2))
    elif args.out is None:
        print(f"{'slip':>7}{'DP [N]':>12}{'T [N m]':>12}{'z [mm]':>10}{'θ1 [deg]':>10}")
        for r in rows:
            print(f"{r['slip']:>7.3g}{r['drawbar_pull_N']:>12.4g}{r['torque_Nm']:>12.4g}"
                  f"{1e3 * r['sinkage_m']:>10.4g}{math.degrees(r['entry_angle_rad']):>10.4g}")
    return 0


def _soil_wheel_figure(rows: list[dict], title: str, path: Path) -> None:
    """Drawbar pull, torque and sinkage against slip."""
    import matplotlib  # only for this figure
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = [r["slip"] for r in rows]
    fig, axes = plt.subplots(3, 1, figsize=(6, 7), sharex=True)
    for ax, (k, f, label) in zip(axes, (("drawbar_pull_N", 1, "drawbar pull [N]"),
                                        ("torque_Nm", 1, "torque [N m]"),
                                        ("sinkage_m", 1e3, "sinkage [mm]")), strict=True):
        ax.plot(s, [f * r[k] for r in rows], "o-", ms=3)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("slip")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    atomic_write(path, png.getvalue())


def traverse_soil(args: argparse.Namespace, model: RoverModel) -> int:
    """``traverse`` on soft soil: ``--soil`` everywhere, else the terrain's own soils."""
    from rover_opt.analysis.soil import run_soil_traverse
    from rover_opt.ground.soil import load_soil

    soil = load_soil(args.soil) if args.soil is not None else None
    step = 0.01 if args.step is None else args.step
    route_states(model, step, "--step", MAX_SOIL_STATES, "on soil ", "about 40 ms each; ")
    speed = args.speed if args.speed > 0 else None
    top_speed(model.rover, speed)
    r = model.param(model.rover.wheel_radius)
    if step > r / 2 and not (args.quiet or args.json):
        print(f"{PROG}: warning: a step of {step:g} m is coarser than half the wheel radius: "
              "ground features narrower than it are missed", file=sys.stderr)
    if speed is None and not (args.quiet or args.json):
        print(f"{PROG}: on soil the wheels must turn: at the rover's drive speed "
              f"{model.rover.drive.speed:g} m/s (--speed to choose)", file=sys.stderr)
    run = run_soil_traverse(model, soil, speed, step, args.out, args.force,
                            progress=not (args.quiet or args.json))
    s = run.summary
    if args.json:
        print(json.dumps(s, indent=2, allow_nan=False))
    else:
        rigid = s["rigid_energy_J"]
        print(f"on {', '.join(s['grounds'])} at {s['speed_m_s']:g} m/s, slip within "
              f"±{s['max_slip_allowed']:g} ({s['states']} states); rigid ground: "
              + (f"{rigid:.4g} J" if rigid is not None else "not crossed either"))
        for mode in ("optimal", "equal"):
            v = s[mode]
            z, sl, mg = v["max_sinkage_m"], v["max_slip"], v["min_drawbar_margin"]
            where = "" if v["feasible"] else " where it has forces"
            if z["value"] is None:
                print(f"{mode:<8} stuck    everywhere")
            else:
                e = f"{v['energy_J']:.4g} J" if v["energy_J"] is not None else "-"
                print(f"{mode:<8} {'crosses' if v['feasible'] else 'stuck':<8} energy {e}, "
                      f"sinkage {1e3 * z['value']:.3g} mm ({z['wheel']}), slip "
                      f"{sl['value']:.3g} ({sl['wheel']}), drawbar margin {mg['value']:.3g} "
                      f"({mg['wheel']} at {mg['at']:.3f} m){where}")
            for (a, b), why in list(zip(v["infeasible_stretches"], v["stuck_because"],
                                        strict=True))[:10]:
                print(f"         stuck for {s['position']} in [{a:.3f}, {b:.3f}] m: {why}")
    if run.folder is not None:
        print(f"wrote {run.folder}/ (soil.csv, soil.png, summary.json)", file=sys.stderr)
    if not s["optimal"]["feasible"]:
        a, b = s["optimal"]["infeasible_stretches"][0]
        print(f"{PROG}: the rover cannot cross this soil, even with a traction controller: for "
              f"{s['position']} in [{a:.3f}, {b:.3f}] m {s['optimal']['stuck_because'][0]}",
              file=sys.stderr)
        return 1
    return 0


def cmd_grade(args: argparse.Namespace) -> int:
    from rover_opt.analysis.grade import grade
    from rover_opt.ground.soil import load_soil
    from rover_opt.rover.rover_file import load_rover

    rover = load_rover(args.rover)
    soil = load_soil(args.soil) if args.soil is not None else None
    top_speed(rover, args.speed)
    if args.mu is not None:
        if soil is not None:
            raise FlagError("--mu", "goes with rigid ground; on --soil the soil sets the pull")
        rover = dataclasses.replace(rover, ground=dataclasses.replace(rover.ground, mu=args.mu))

    def tell(a: float, res: dict[str, bool]) -> None:
        if not (args.quiet or args.json):
            print(f"slope {a:6.2f} deg: optimal {'crosses' if res['optimal'] else 'stuck'}, "
                  f"equal {'crosses' if res['equal'] else 'stuck'}", file=sys.stderr)

    res = grade(rover, soil, args.speed, args.tol, args.upper, progress=tell,
                downhill=args.downhill)
    d = res.as_dict()
    if args.json:
        print(json.dumps(d, indent=2, allow_nan=False))
    else:
        for mode in ("optimal", "equal"):
            v = d[mode]
            more = " (the steepest tried: at least this)" if v["at_upper_bound"] else ""
            why = f"; steeper: {v['limited_by']}" if v["limited_by"] else ""
            if not v["crosses_flat"]:  # not a grade of 0: no slope at all, flat ground neither
                print(f"grade {mode:<8} none: it does not hold its speed on flat ground"
                      + (f" ({v['limited_by']})" if v["limited_by"] else ""))
                continue
            print(f"grade {mode:<8} {v['grade_deg']:.2f} deg = {v['grade_percent']:.1f} %"
                  f"{more}{why}")
        print(f"{d['direction']} on {d['ground']} at {d['speed_m_s']:g} m/s, "
              f"{d['slopes_tried']} slopes tried")
    if not d["optimal"]["crosses_flat"]:
        print(f"{PROG}: the rover does not even hold its speed on flat {d['ground']} ground "
              "with a traction controller", file=sys.stderr)
        return 1
    return 0
