"""Command line: a thin layer over the library. ``main(argv) -> int``.

Exit codes: 0 success; 1 a computed negative outcome (infeasible traction, optimizer not
converged); 2 bad input (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import AssemblyError, ConfigError, RoverOptError, SweepInterrupted
from .util import staged_folder

DATA = Path(__file__).parent / "data"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        raise ConfigError("<command line>", self.prog, message)


def _load(args: argparse.Namespace):
    from .dynamics import RoverModel
    from .mechanism import load_rover
    from .terrain import check_followable, load_terrain

    rover = load_rover(args.rover)
    tpath = args.terrain or str(DATA / "bump.yaml")
    terrain = load_terrain(tpath)
    model = RoverModel(rover, terrain)
    r = model.param(rover.wheel_radius)
    check_followable(terrain, r, model.kin.route(model.theta0), tpath)
    return model


def _lists(a: Any) -> Any:
    return np.asarray(a, dtype=float).tolist()


def cmd_inspect(args: argparse.Namespace) -> int:
    from .traction import TractionController

    model = _load(args)
    R = model.rover
    th = model.theta0
    u = R.drive.speed if args.u is None else args.u
    lo, _ = model.kin.route(th)
    # March from the start of the route so the pose is on the reference branch.
    xs = np.linspace(lo, args.x2, max(2, int(abs(args.x2 - lo) / 2e-3) + 1))
    c = model.kin.march(xs, th)[-1]
    t = model.evaluate(c, th)
    tc = TractionController(model)
    qp, eq = tc.solve(t, u), tc.equal(t, u)
    k = [model.param(str(sp.stiffness)) if str(sp.stiffness) in R.parameters
         else float(sp.stiffness) for sp in R.springs]
    out = {
        "rover": R.name, "terrain": model.terrain.name, "x2": args.x2, "u": u,
        "x": _lists(c[: model.nw]),
        "angles": {a: float(c[model.nw + i]) for i, a in enumerate(R.angles)},
        "M": t["M"], "N": t["N"], "W": t["W"],
        "K": t["kK"] / k[0] if len(k) == 1 else None, "kK": t["kK"],
        "E": _lists(t["E"]),
        "contact": {"N_x": _lists(t["Nx0"] + t["Nx2"] * u**2),
                    "N_tau": _lists(np.atleast_2d(t["Ntau"])),
                    "f_x": _lists(t["fx0"] + t["fx2"] * u**2),
                    "f_tau": _lists(np.atleast_2d(t["ftau"]))},
        "traction": {"feasible": qp.feasible, "tau_qp": _lists(qp.tau),
                     "tau_equal": _lists(eq.tau), "equal_feasible": eq.feasible,
                     "violations_qp": [v.__dict__ for v in qp.violations],
                     "violations_equal": [v.__dict__ for v in eq.violations]},
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(yaml.safe_dump(out, sort_keys=False))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from .report import fig8, rover_snapshots
    from .simulate import forward_dynamics, inverse_dynamics

    model = _load(args)
    R, th = model.rover, model.theta0
    final = Path(args.out) if args.out else Path("runs") / f"simulate-{R.name}-{args.mode}"
    with staged_folder(final, args.force) as tmp:
        progress = not args.quiet
        if args.mode == "inverse":
            res = inverse_dynamics(model, th, speed=args.speed, step=args.step, progress=progress)
            data, C = res.data, res.route.C
            ok = res.success
            summary = {"mode": "inverse", "speed": res.speed, "nodes": len(data),
                       "qp_feasible_everywhere": res.success,
                       "equal_feasible_everywhere": bool(data["feasible_eq"].all()),
                       "qp_infeasible": res.infeasible_qp[:20],
                       "equal_infeasible": res.infeasible_equal[:20],
                       "energy_qp_J": float(np.trapezoid(data["power_qp"], data["t"])),
                       "energy_equal_J": float(np.trapezoid(data["power_eq"], data["t"]))}
            fig8(data, model, tmp / "fig8.png",
                 f"{R.name}: inverse dynamics at {res.speed} m/s (solid QP, dashed equal)")
        else:
            res = forward_dynamics(model, th, speed=args.speed, dt=args.dt,
                                   stop_at_first=args.stop_at_first, progress=progress)
            data = res.data
            C = data[R.coordinate_names].to_numpy()
            ok = res.reached_end
            summary = {"mode": "forward", "reached_end": res.reached_end,
                       "stopped_at_first_event": res.stopped_early,
                       "events": [{"t0": a, "t1": b, "wheel": w, "kind": k}
                                  for a, b, w, k in res.events]}
            fig8(data, model, tmp / "fig8.png", f"{R.name}: forward dynamics, equal torques "
                 "(PI); shaded: slip (red), lift-off (orange)", tags=("",), events=res.events)
        cg = np.asarray(model.cg.map(len(C))(C.T, th)[0]).T
        rover_snapshots(model, C, th, tmp / "rover.png", f"{R.name} on {model.terrain.name}",
                        cg=cg)
        data.to_csv(tmp / "series.csv", index=False)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    print(json.dumps(summary, indent=2, default=float))
    print(f"wrote {final}/ (series.csv, summary.json, fig8.png, rover.png)", file=sys.stderr)
    return 0 if ok else 1


def cmd_speed_limit(args: argparse.Namespace) -> int:
    from .simulate import speed_limit

    model = _load(args)
    sl = speed_limit(model, step=args.step, progress=not args.quiet)
    print(json.dumps(sl.__dict__, indent=2, default=float))
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from .study import run_study

    res = run_study(args.study, out=args.out, force=args.force, quick=args.quick,
                    progress=not args.quiet)
    s = res.summary
    rows = [("metric", "initial", "optimized")] + [
        (k, f"{s['initial'][k]:.4g}", f"{s['optimized'][k]:.4g}") for k in s["initial"]]
    for r in rows:
        print(f"{r[0]:<22}{r[1]:>12}{r[2]:>12}")
    print(f"status: {res.status} (Ipopt: {s['solver_status']}, {s['iterations']} iterations, "
          f"{s['solve_seconds']:.1f} s); wrote {res.folder}/")
    if not res.success:
        why = s["binding_constraints"][:5] if res.status in ("infeasible", "not_converged") \
            else s["verification_violations"][:5]
        print("rover-opt: the design is not reported as optimal: " + "; ".join(why),
              file=sys.stderr)
        return 1
    return 0


def cmd_pareto(args: argparse.Namespace) -> int:
    from .dynamics import RoverModel
    from .report import pareto_figure
    from .study import load_study
    from .sweep import METRIC_OF, front_table, is_monotone, run_pareto

    objs = tuple(o.strip() for o in args.objectives.split(","))
    if len(objs) != 2:
        raise ConfigError("<command line>", "--objectives", "give two objectives, e.g. "
                          "energy,peak_torque")
    res = run_pareto(args.study, objs, args.points, out=args.out, workers=args.workers,
                     executor=args.executor, scheduler=args.scheduler, force=args.force,
                     quick=args.quick, progress=not args.quiet)
    a, b = objs
    table = front_table(res.front, a, b)
    from .util import atomic_write
    atomic_write(res.folder / "front.csv", table.to_csv(index=False))
    if args.csv:
        atomic_write(args.csv, res.store.to_csv(index=False))
    study, rover, terrain = load_study(args.study, args.quick)
    pareto_figure(res.front, RoverModel(rover, terrain), METRIC_OF[a], METRIC_OF[b],
                  res.folder / "front.png", f"{study.name}: {a} vs {b} (ε-constraint)")
    summary = {"study": study.name, "objectives": [a, b], "points": args.points,
               "optimal": int((res.front["status"] == "optimal").sum()),
               "failed": res.n_failed, "monotone": is_monotone(res.front)}
    atomic_write(res.folder / "summary.json", json.dumps(summary, indent=2))
    cols = ["idx", "kind", "status", METRIC_OF[a], METRIC_OF[b]]
    print(table[cols].to_string(index=False))
    print(f"wrote {res.folder}/ (store.sqlite, front.csv, front.png, summary.json)")
    return 0 if res.success else 1


def cmd_compare(args: argparse.Namespace) -> int:
    from .compare import run_compare

    res = run_compare(args.spec, out=args.out, force=args.force, quick=args.quick,
                      progress=not args.quiet)
    print(res.table.to_string(index=False))
    print(f"wrote {res.folder}/ (compare.csv, compare.png, summary.json, one folder per study)")
    return 0 if res.success else 1


def cmd_check(args: argparse.Namespace) -> int:
    """Check a study, rover or terrain file (told apart by its top-level keys) without solving
    anything; one line on success, a ConfigError or AssemblyError (exit 2) otherwise."""
    from .study import check_rover, check_study, check_terrain
    from .validate import mapping, read_yaml

    d = mapping(args.file, "<top>", read_yaml(args.file))
    # Keys only one kind has, so that a file missing one (e.g. objective) still gets its
    # loader's "missing" message.
    kind = "study" if {"objective", "design", "rover"} & set(d) else \
        "rover" if {"wheels", "parameters", "points", "bodies"} & set(d) else \
        "terrain" if {"features", "route"} & set(d) else None
    if kind is None:
        hint = "; a compare file (has studies): check each study it lists" \
            if "studies" in d else ""
        raise ConfigError(args.file, "<top>", "not a study (has objective), a rover (has wheels) "
                          f"or a terrain (has features or route){hint}")
    for opt, ok in (("terrain", "rover"), ("rover", "terrain")):
        if getattr(args, opt) is not None and kind != ok:
            raise ConfigError("<command line>", f"--{opt}", f"only for checking a {ok}; "
                              f"{args.file} is a {kind}")
    if kind == "study":
        i = check_study(args.file)
        print(f"ok: study {i['name']} (rover {i['rover']}, {i['free']} free parameters, "
              f"{i['nodes']} nodes, route [{i['route'][0]:.3f}, {i['route'][1]:.3f}] m)")
    elif kind == "rover":
        i = check_rover(args.file, args.terrain)
        print(f"ok: rover {i['name']} ({i['wheels']} wheels, {i['parameters']} parameters, "
              f"terrain {i['terrain']}, route [{i['route'][0]:.3f}, {i['route'][1]:.3f}] m)")
    else:
        rover = args.rover or Path(__file__).resolve().parents[1] / "configs" / "cedra.yaml"
        if not Path(rover).is_file():
            raise ConfigError("<command line>", "--rover", "give the rover to check the terrain "
                              "with (configs/cedra.yaml is not next to the package)")
        i = check_terrain(args.file, rover)
        n = i["features"]
        print(f"ok: terrain {i['name']} ({n} feature{'' if n == 1 else 's'}, checked with rover "
              f"{i['rover']}, route [{i['route'][0]:.3f}, {i['route'][1]:.3f}] m)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="rover-opt", description="Rover suspension dynamics and design optimization")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def common(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("rover", help="rover description YAML (e.g. configs/cedra.yaml)")
        sp.add_argument("--terrain", help="terrain YAML (default: the reference bump)")

    sp = sub.add_parser("inspect", help="kinematics, eq. 54 terms, ground-force maps at one x2")
    common(sp)
    sp.add_argument("--x2", type=float, required=True, help="reference wheel contact x, m")
    sp.add_argument("--u", type=float, help="speed, m/s (default: the drive speed)")
    sp.add_argument("--json", action="store_true", help="print JSON (default YAML)")
    sp.set_defaults(func=cmd_inspect)

    sp = sub.add_parser("simulate", help="inverse or forward dynamics over the route")
    common(sp)
    sp.add_argument("--mode", choices=("inverse", "forward"), default="inverse")
    sp.add_argument("--out", help="output folder (default runs/simulate-<rover>-<mode>)")
    sp.add_argument("--force", action="store_true", help="overwrite an existing folder")
    sp.add_argument("--speed", type=float, help="speed, m/s (default: the drive speed)")
    sp.add_argument("--step", type=float, default=1e-3, help="inverse: x2 step, m")
    sp.add_argument("--dt", type=float, default=2e-3, help="forward: time step, s")
    sp.add_argument("--stop-at-first", action="store_true",
                    help="forward: stop at the first slip or lift-off")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=cmd_simulate)

    sp = sub.add_parser("study", help="optimize a design (YAML study) and verify it")
    sp.add_argument("study", help="study YAML (e.g. studies/cedra_energy.yaml)")
    sp.add_argument("--out", help="run folder (default runs/<study name>)")
    sp.add_argument("--force", action="store_true", help="overwrite an existing run folder")
    sp.add_argument("--quick", action="store_true", help="the study's quick settings (CI)")
    sp.add_argument("--quiet", action="store_true", help="no progress lines")
    sp.set_defaults(func=cmd_study)

    sp = sub.add_parser("pareto", help="ε-constraint Pareto front of two objectives")
    sp.add_argument("study", help="study YAML (its design, constraints and settings)")
    sp.add_argument("--objectives", default="energy,peak_torque",
                    help="two of energy, peak_torque, cg_straightness (default energy,peak_torque)")
    sp.add_argument("--points", type=int, default=11, help="points on the front, >= 2")
    sp.add_argument("--out", help="run folder (default runs/pareto-<study>-<a>-<b>)")
    sp.add_argument("--workers", type=int, default=1, help="parallel worker processes")
    sp.add_argument("--executor", choices=("pool", "dask"), default="pool")
    sp.add_argument("--scheduler", help="dask scheduler address (default: a LocalCluster)")
    sp.add_argument("--csv", help="also export the whole store to this CSV file")
    sp.add_argument("--force", action="store_true", help="discard an existing store")
    sp.add_argument("--quick", action="store_true", help="the study's quick settings")
    sp.add_argument("--quiet", action="store_true")
    sp.set_defaults(func=cmd_pareto)

    sp = sub.add_parser("compare", help="optimize for several objectives, compare all metrics")
    sp.add_argument("spec", help="compare YAML (e.g. studies/compare_cg_vs_dynamic.yaml)")
    sp.add_argument("--out", help="run folder (default runs/<name>)")
    sp.add_argument("--force", action="store_true")
    sp.add_argument("--quick", action="store_true")
    sp.add_argument("--quiet", action="store_true")
    sp.set_defaults(func=cmd_compare)

    sp = sub.add_parser("speed-limit", help="highest speed with equal and with QP torques")
    common(sp)
    sp.add_argument("--step", type=float, default=5e-3, help="x2 step, m")
    sp.add_argument("--quiet", action="store_true")
    sp.set_defaults(func=cmd_speed_limit)

    sp = sub.add_parser("check", help="check a study, rover or terrain file without solving")
    sp.add_argument("file", help="study, rover or terrain YAML (told apart by its keys)")
    sp.add_argument("--terrain", help="rover: the terrain to check it on (default: the bump)")
    sp.add_argument("--rover", help="terrain: the rover to check it with (default: "
                    "configs/cedra.yaml)")
    sp.set_defaults(func=cmd_check)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code."""
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args))
    except (ConfigError, AssemblyError) as e:
        print(f"rover-opt: error: {e}", file=sys.stderr)
        return 2
    except SweepInterrupted as e:
        print(f"rover-opt: {e}", file=sys.stderr)
        return 1
    except RoverOptError as e:
        print(f"rover-opt: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rover-opt: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - silence the flush at exit
        return 0


if __name__ == "__main__":
    sys.exit(main())
