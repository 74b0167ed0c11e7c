"""The commands: each turns its flags into a library call, the result into a short
printout, and a library error about a flag's value into that flag's error.

Each command imports the part of the library it calls when it runs: the design layer and the
runs load pandas, the plots matplotlib, the exports MuJoCo, and with all of them at the top
every command, ``--help`` and every one-line error would start in 0.9 s instead of 0.3 s.
What all commands share (the model, the rover file, run folders, the state) is imported here.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
from pathlib import Path

import yaml

from rover_opt.analysis.state import OutsideRoute, inspect_state
from rover_opt.cli.flags import (
    FORWARD_T_MAX,
    MAX_MUJOCO_TIME,
    MAX_STEPS,
    PROG,
    route_states,
    top_speed,
)
from rover_opt.core.errors import ArgumentError, ConfigError, FlagError, SolverError
from rover_opt.core.runs import RunOwner, atomic_write, check_writable, staged_folder
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.rover_file import load_rover


def _load(args: argparse.Namespace):
    """The model of ``args.rover`` on ``args.terrain`` (default: the reference bump), with its
    route checked."""
    return RoverModel.from_files(args.rover, args.terrain)


def cmd_inspect(args: argparse.Namespace) -> int:


    model = _load(args)
    try:
        out = inspect_state(model, args.x_ref, args.u, progress=not args.json)
    except OutsideRoute as e:
        raise FlagError("--x-ref", str(e)) from None
    print(json.dumps(out, indent=2) if args.json else yaml.safe_dump(out, sort_keys=False))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from rover_opt.analysis.simulate import run_simulation


    model = _load(args)
    if args.mode == "inverse":
        route_states(model, args.step, "--step")
    elif FORWARD_T_MAX / args.dt > MAX_STEPS:
        raise FlagError("--dt", f"{args.dt:g} s gives more than {MAX_STEPS} steps in "
                        f"{FORWARD_T_MAX:g} s; at least {FORWARD_T_MAX / MAX_STEPS:g} s")
    run = run_simulation(model, args.mode, args.out, args.force, args.speed, args.step, args.dt,
                         args.stop_at_first, progress=not args.quiet)
    print(json.dumps(run.summary, indent=2, default=float))
    print(f"wrote {run.folder}/ (series.csv, summary.json, fig8.png, rover.png)",
          file=sys.stderr)
    if run.success:
        return 0
    s = run.summary
    if s["mode"] == "inverse":
        st = s["qp_infeasible"][0]
        print(f"{PROG}: the traction QP is infeasible on {len(s['qp_infeasible'])} stretch"
              f"{'es' * (len(s['qp_infeasible']) != 1)} ({s['qp_infeasible_states']} states), "
              f"first {model.kin.position_name} = {st['from_m']:.4f} … {st['to_m']:.4f} m: "
              + "; ".join(st["causes"]), file=sys.stderr)
    else:
        print(f"{PROG}: the forward run did not reach the end of the route"
              + (f" (first event: {s['events'][0]['wheel']} {s['events'][0]['kind']} at "
                 f"t = {s['events'][0]['t0']:.2f} s)" if s["events"] else ""), file=sys.stderr)
    return 1


def cmd_speed_limit(args: argparse.Namespace) -> int:
    from rover_opt.analysis.simulate import speed_limit


    model = _load(args)
    route_states(model, args.step, "--step")
    sl = speed_limit(model, step=args.step, progress=not args.quiet)
    print(json.dumps(sl.__dict__, indent=2, default=float))
    return 0


def cmd_traverse(args: argparse.Namespace) -> int:
    from rover_opt.analysis.traverse import run_traverse
    from rover_opt.cli.soil_commands import traverse_soil

    model = _load(args)
    if args.soil is not None or model.terrain.soft:
        return traverse_soil(args, model)
    args.step = 1e-3 if args.step is None else args.step
    route_states(model, args.step, "--step")
    run = run_traverse(model, speed=args.speed, step=args.step, out=args.out, force=args.force,
                       progress=not (args.quiet or args.json))
    s = run.summary
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        for mode, v in s["mu_required"].items():
            mx = v["max"] if isinstance(v["max"], str) else f"{v['max']:.4f}"
            print(f"mu_required {mode:<8} {mx:>8}  at {s['position']} = {v['at']:.4f} m "
                  f"({v['state']})")
    if run.folder is not None:
        print(f"wrote {run.folder}/ (mu_required.csv, mu_required.png, summary.json)",
              file=sys.stderr)
    if not args.json:
        _print_stretches(run.profile, s["position"])
    need, mu = s["mu_required"]["optimal"]["max"], s["mu"]
    if need == "inf":
        first = run.profile.infeasible("optimal")[0].describe(s["position"])
        print(f"{PROG}: the rover cannot cross: no torques meet the limits, even with a "
              f"traction controller, first at {first}", file=sys.stderr)
        return 1
    if need > mu:
        print(f"{PROG}: the rover cannot cross with μ = {mu:g}: it needs {need:.4g} even with "
              "a traction controller (friction binds)", file=sys.stderr)
        return 1
    return 0


def _print_stretches(prof, position: str, most: int = 10) -> None:
    """Where no torques cross, per mode: each stretch of the route and what binds there."""
    for mode in ("optimal", "equal"):
        bad = prof.infeasible(mode)
        if bad:
            print(f"no {mode} torques meet the limits on {len(bad)} stretch"
                  f"{'es' * (len(bad) != 1)}:")
        for st in bad[:most]:
            print(f"  {st.describe(position)}")
        if len(bad) > most:
            print(f"  … and {len(bad) - most} more (all of them: --json)")


def cmd_climb(args: argparse.Namespace) -> int:
    from rover_opt.analysis.traverse import run_climb
    from rover_opt.design.study import check_rover

    # A linkage that does not assemble would fail every height tried and "climb" 0 m: refuse
    # it as check does (about a second).
    check_rover(args.rover, None)
    rover = load_rover(args.rover)
    res = run_climb(rover, mu=args.mu, speed=args.speed, tol=args.tol, upper=args.upper,
                    progress=not (args.quiet or args.json))
    d = res.as_dict()
    if args.json:
        print(json.dumps(d, indent=2))
    else:
        for mode in ("optimal", "equal"):
            v = d[mode]
            more = (" (the tallest step tried: at least this)" if v["at_upper_bound"] else
                    f" (crossed {_m(v['crossed_m'])} m, not {_m(v['not_crossed_m'])} m)")
            print(f"climb {mode:<8} {_m(v['height_m'])} m = {v['height_over_r']:.3g} r{more}")
            if v.get("why_not"):
                print(f"  at {_m(v['not_crossed_m'])} m: {v['why_not']}")
        n = len(res.evaluations)
        print(f"with mu = {res.mu:g} at {res.speed:g} m/s, {n} step{'s' * (n != 1)} tried")
    return 0


def _m(v: float) -> str:
    """A height in m to 0.1 mm, or to 3 digits below 1 mm (a tiny --upper is not 0.0000)."""
    return f"{v:.3g}" if 0 < abs(v) < 1e-3 else f"{v:.4f}"


def cmd_study(args: argparse.Namespace) -> int:
    from rover_opt.design.study import run_study


    res = run_study(args.study, out=args.out, force=args.force, quick=args.quick,
                    progress=not args.quiet)
    s = res.summary
    rows = [("metric", "initial", "optimized")] + [
        (k, f"{s.initial[k]:.4g}", f"{s.optimized[k]:.4g}") for k in s.initial]
    for r in rows:
        print(f"{r[0]:<22}{r[1]:>12}{r[2]:>12}")
    sp = s.speed_profile
    if sp and "constant_speed_same_time" in sp:
        print(f"speed profile: {sp['speed_min_m_s']:.3g}–{sp['speed_max_m_s']:.3g} m/s over "
              f"{s.traversal_time_s:.4g} s; at the constant {sp['constant_speed_m_s']:.4g} m/s "
              f"of the same time this design takes {sp['constant_speed_same_time']['energy_J']:.4g}"
              f" J")
        tr = sp.get("tracking", {})
        if tr.get("events"):
            ev = "; ".join(f"{e['wheel']} {e['kind']} {e['t0']:.2f}–{e['t1']:.2f} s"
                           for e in tr["events"][:4])
            print(f"{PROG}: warning: the forward run tracking the profile (equal PI corrections "
                  f"on the planned torques) flags {ev}", file=sys.stderr)
    oos = s.out_of_sample
    if oos:
        print(f"on {oos['profiles']} fresh profiles (training seeds "
              f"{s.training_seeds[0]}–{s.training_seeds[-1]}; mean [95 % interval]):")
        for k in ("energy_J", "peak_torque_Nm", "mu_required_optimal", "min_normal_margin_N"):
            m = oos["metrics"].get(k)
            if m and m["n"]:
                print(f"  {k:<22}{m['mean']:>10.4g}  [{m['ci95'][0]:.4g}, {m['ci95'][1]:.4g}]"
                      f"   training {s.in_sample[k]['mean']:.4g}")
        print(f"  {oos['feasible']} of {oos['profiles']} keep every constraint: 95 % lower "
              f"bound {oos['chance_lower_bound']:.3f} (chance {oos['chance']:g})")
    print(f"status: {res.status} (Ipopt: {s.solver_status}, {s.iterations} iterations, "
          f"{s.solve_seconds:.1f} s); wrote {res.folder}/")
    if not res.success:
        print(f"{PROG}: the design is not reported as optimal: "
              + "; ".join(s.reasons()), file=sys.stderr)
        return 1
    return 0


def cmd_pareto(args: argparse.Namespace) -> int:
    from rover_opt.design.sweep import METRIC_OF, front_table, run_pareto


    objs = tuple(o.strip() for o in args.objectives.split(","))
    if len(objs) != 2:
        raise FlagError("--objectives", "give two objectives, e.g. energy,peak_torque")
    if args.scheduler is not None and args.executor != "dask":
        raise FlagError("--scheduler", "goes with --executor dask")
    res = run_pareto(args.study, objs, args.points, out=args.out, workers=args.workers,
                     executor=args.executor, scheduler=args.scheduler, force=args.force,
                     quick=args.quick, progress=not args.quiet, csv=args.csv)
    a, b = objs
    table = front_table(res.front, a, b)
    print(table[["idx", "kind", "status", METRIC_OF[a], METRIC_OF[b]]].to_string(index=False))
    print(f"wrote {res.folder}/ (store.sqlite, front.csv, front.png, summary.json)")
    return 0 if res.success else 1


def cmd_compare(args: argparse.Namespace) -> int:
    import pandas as pd

    from rover_opt.design.compare import run_compare



    res = run_compare(args.spec, out=args.out, force=args.force, quick=args.quick,
                      progress=not args.quiet, workers=args.workers)
    with pd.option_context("display.width", 200, "display.max_columns", 30,
                           "display.float_format", "{:.4g}".format):
        print(res.table.to_string(index=False))
    print(f"wrote {res.folder}/ (compare.csv, compare.png, summary.json, inputs/, one folder "
          "per study)")
    if not res.success:  # the reason belongs on stderr too, not only in the table
        bad = [f"{k} {v}" + (f" ({res.reasons[k]})" if res.reasons.get(k) else "")
               for k, v in res.statuses.items() if v != "optimal"]
        print(f"{PROG}: not every study is optimal: {'; '.join(bad)} (each folder's summary.json "
              "says more)", file=sys.stderr)
        return 1
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    """Check a study, rover or terrain file (told apart by its top-level keys) without solving
    anything; one line on success."""
    from rover_opt.design.compare import load_compare
    from rover_opt.design.study import check_rover, check_study, check_terrain, file_kind

    kind = file_kind(args.file)
    for opt, ok in (("terrain", "rover"), ("rover", "terrain")):
        if getattr(args, opt) is not None and kind != ok:
            raise FlagError(f"--{opt}", f"only for checking a {ok}; {args.file} is a {kind}")
    if kind == "compare":

        c = load_compare(args.file)
        rovers = ", ".join(f"{k} {v['total_mass_kg']:.4g} kg" for k, v in c.rovers.items())
        print(f"ok: compare {c.name} ({len(c.runs)} studies; rovers {rovers}; every derived "
              "study checked)")
    elif kind == "study":
        i = check_study(args.file)
        print(f"ok: study {i['name']} (rover {i['rover']}, {i['free']} free parameters, "
              f"{i['nodes']} nodes, route [{i['route'][0]:.3f}, {i['route'][1]:.3f}] m)")
    elif kind == "rover":
        i = check_rover(args.file, args.terrain)
        print(f"ok: rover {i['name']} ({i['wheels']} wheels, {i['parameters']} parameters, "
              f"terrain {i['terrain']}, route [{i['route'][0]:.3f}, {i['route'][1]:.3f}] m)")
    else:
        if args.rover is not None and not Path(args.rover).is_file():
            raise FlagError("--rover", f"no such file: {args.rover}")  # not the default's fault
        rover = args.rover or Path(__file__).resolve().parents[2] / "configs" / "cedra.yaml"
        if not Path(rover).is_file():
            raise FlagError("--rover", "give the rover to check the terrain with "
                            "(configs/cedra.yaml is not next to the package)")
        i = check_terrain(args.file, rover)
        n = i["features"]
        print(f"ok: terrain {i['name']} ({n} feature{'' if n == 1 else 's'}, checked with rover "
              f"{i['rover']}, route [{i['route'][0]:.3f}, {i['route'][1]:.3f}] m)")
    return 0


def cmd_draw(args: argparse.Namespace) -> int:
    from rover_opt.plots.drawing import parameter_figure  # matplotlib: only for this command

    rover = load_rover(args.rover)
    out = _new_file(Path(args.out) if args.out else Path(f"{rover.name}_parameters.png"),
                    (".png",), args.force)
    png = io.BytesIO()
    parameter_figure(rover, png)
    try:
        atomic_write(out, png.getvalue())
    except OSError as e:
        raise FlagError("--out", f"cannot write {out} ({e.strerror})") from None
    print(f"wrote {out}")
    return 0


def _new_file(out: Path, suffixes: tuple[str, ...], force: bool) -> Path:
    """An output file that may be written: the right suffix, not a folder, not an existing
    file unless --force."""
    if out.suffix.lower() not in suffixes:
        raise FlagError("--out", f"must be a {' or '.join(suffixes)} file, got {str(out)[:80]}")
    if out.is_dir():
        raise FlagError("--out", f"{out} is a folder; give the file's name")
    if (out.exists() or out.is_symlink()) and not force:
        raise FlagError("--out", f"{out} exists; pass --force to replace it, or another --out")
    try:  # before any work: a folder that cannot be made or written is a flag error now
        out.parent.mkdir(parents=True, exist_ok=True)
        if not os.access(out.parent, os.W_OK):
            raise PermissionError(13, "Permission denied")
    except OSError as e:
        raise FlagError("--out", f"cannot write {out} ({e.strerror or e})") from None
    return out


def _folder_writable(out: Path) -> None:
    """Refuse a run folder ``--out`` that cannot be made: its nearest existing ancestor must be
    a folder this process can write into (a probe folder is made there and removed)."""
    anc = out.absolute()
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise FlagError("--out", f"cannot write {out}: {anc} is not a folder")
    try:  # a real probe: access() says yes to root on a read-only file system
        os.rmdir(tempfile.mkdtemp(prefix=".rover-opt-probe-", dir=anc))
    except OSError as e:
        raise FlagError("--out", f"cannot write {out}: {anc} is not writable "
                        f"({e.strerror or e})") from None


def cmd_export_mujoco(args: argparse.Namespace) -> int:
    from rover_opt.export.mjcf import export_mujoco


    out = _new_file(Path(args.out), (".xml",), args.force)
    model = _load(args)
    if model.terrain.soft:
        print(f"{PROG}: note: MuJoCo's ground is rigid: the terrain's shape is exported, its "
              "soil is not", file=sys.stderr)
    ex = export_mujoco(model, mu=args.mu, track=args.track)
    try:
        import mujoco
    except ImportError:
        mujoco = None
    if mujoco is not None:  # prove it loads before writing it
        m = mujoco.MjModel.from_xml_string(ex.xml)
        checked = (f"loads in MuJoCo {mujoco.__version__}: {m.nbody - 1} bodies, {m.nv} "
                   f"degrees of freedom, {m.nu} motors, {m.neq} equalities, "
                   f"{float(m.body_mass.sum()):.3f} kg")
    else:
        checked = "not loaded: the mujoco package is not installed (pip install mujoco)"
    try:
        atomic_write(out, ex.xml)
    except OSError as e:
        raise FlagError("--out", f"cannot write {out} ({e.strerror})") from None
    print(f"wrote {out} ({len(ex.wheels)} physical wheels, track {ex.track:.3f} m); {checked}")
    return 0


def cmd_validate_mujoco(args: argparse.Namespace) -> int:
    from rover_opt.export.mujoco_run import import_mujoco, validate_mujoco, write_validation


    model = _load(args)
    if model.terrain.soft:
        raise ConfigError(args.terrain, "soil" if model.terrain.soil is not None else
                          "soil_patches", "MuJoCo has no soft soil: validate-mujoco "
                          "compares the planar model with MuJoCo on rigid ground only (use a "
                          "terrain without soil: and soil_patches:)")
    import_mujoco()
    R = model.rover
    u = R.drive.speed if args.speed is None else args.speed
    top_speed(R, u)
    lo, hi = model.kin.route(model.theta0)
    if (hi - lo) / u > MAX_MUJOCO_TIME:
        raise FlagError("--speed", f"{u:g} m/s takes {(hi - lo) / u:.0f} s over the "
                        f"{hi - lo:.2f} m route; at most {MAX_MUJOCO_TIME:g} s of MuJoCo time "
                        f"(a speed of at least {(hi - lo) / MAX_MUJOCO_TIME:.3g} m/s)")
    out = Path(args.out) if args.out else Path("runs") / f"validate-mujoco-{model.rover.name}"
    check_writable(out, RunOwner("validate-mujoco", model.rover.name), args.force)
    _folder_writable(out)  # before the drive, not after it
    run = validate_mujoco(model, speed=args.speed, torques=args.torques, mu=args.mu,
                          progress=not args.quiet)
    folder = write_validation(run, model, out, args.force)
    s = {k: v for k, v in run.summary.items() if not k.startswith("static_loads")}
    print(json.dumps(s, indent=2))
    print(f"wrote {folder}/ (summary.json, series.csv, planar.csv, validation.png, model.xml, "
          "frames.npz: rover-opt animate it)", file=sys.stderr)
    if not run.summary["reached_end"]:
        print(f"{PROG}: the MuJoCo rover did not reach the end of the route", file=sys.stderr)
        return 1
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    out = _new_file(Path(args.out), (".gif",), args.force)
    try:
        n = _animate(args, out)
    except OSError as e:
        if e.filename == str(out):  # the GIF itself could not be written
            raise FlagError("--out", f"cannot write {out} ({e.strerror or e})") from None
        raise
    print(f"wrote {out} ({n} frames)")
    return 0


def _animate(args: argparse.Namespace, out: Path) -> int:
    """The GIF of ``args.source``: the frames written."""
    # animations load matplotlib: only for this command
    from rover_opt.export.animate import animate_source

    try:
        return animate_source(args.source, out, terrain=args.terrain, render=args.render,
                              fps=args.fps)
    except ArgumentError as e:  # the source is the positional argument, not a --flag
        if e.name != "source":
            raise  # main reports it as its flag
        raise FlagError("source", e.message) from None


def cmd_codegen_traction(args: argparse.Namespace) -> int:
    """Generate the traction controller as C into a run folder, build it with cc when there is
    one, and check its torques and status codes against the Python controller."""
    from rover_opt.export.codegen import codegen_traction
    from rover_opt.export.harness import build_harness, compiler, self_check


    model = _load(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise FlagError("--out", f"{out} is a file; give a folder")
    if out.is_dir() and any(out.iterdir()) and not args.force:
        raise FlagError("--out", f"{out} exists and is not empty; pass --force to replace it, "
                        "or another --out")
    owner = RunOwner("codegen-traction", model.rover.name)
    cc = compiler()
    with staged_folder(out, owner, args.force) as tmp:
        code = codegen_traction(model, tmp)
        check = None
        if cc is not None:
            try:
                exe, warnings = build_harness(tmp, cc)
                check = self_check(model, exe)
            except RuntimeError as e:
                raise SolverError(str(e)) from None
            if warnings:
                print(f"{PROG}: compiler warnings:\n{warnings}", file=sys.stderr)
    print(f"wrote {out}/ (traction.c, traction.h, harness.c, README.md"
          f"{', harness' if cc else ''}): {model.rover.name}, {model.nw} wheels, "
          f"{code.newton_steps} Newton steps per call")
    if check is None:
        print(f"{PROG}: no C compiler (cc): not built nor checked; build with "
              "`cc -O2 -o harness harness.c traction.c -lm`", file=sys.stderr)
    else:
        print(f"self-check: {check['states']} states of the route, torques within "
              f"{check['max_rel_error']:.1e} of the Python controller, same status codes")
    return 0
