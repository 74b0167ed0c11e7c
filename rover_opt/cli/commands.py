"""Command line: argument parsing and exit codes over the library. ``main(argv) -> int``.

Every command is a call into the library, which computes and writes; this module turns
flags into arguments, results into a short printout, and errors into one line on stderr
with an exit code (:data:`EXIT_CODES`).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import re
import sys
import traceback
from pathlib import Path

from rover_opt.core.errors import (
    ConfigError,
    FlagError,
    RoverOptError,
    SolverError,
    SweepIncomplete,
    UsageError,
)
from rover_opt.core.util import clear_interrupt, interrupted, sigint_flag
from rover_opt.core.version import __version__

PROG = "rover-opt"

EXIT_CODES = {
    0: "done",
    1: "a computed negative outcome: not optimal, traction infeasible, a front incomplete",
    2: "bad input: one line names the file or flag, the key and what is allowed",
    3: "a numerical solver failed where it should not, or a sweep's worker died",
    4: "an internal error (a bug; --debug shows the traceback)",
    130: "interrupted (Ctrl-C): nothing half-written is left, a rerun resumes or restarts",
}
EPILOG = "exit codes:\n" + "\n".join(f"  {k:<5}{v}" for k, v in EXIT_CODES.items())

# Flag limits: beyond them a value is a typo, and the run would take hours or never end.
MAX_SPEED = 100.0        # m/s
MAX_STATES = 200_000     # states of an inverse run or a speed-limit scan
MAX_DT = 0.05            # s, forward run
MAX_STEPS = 600_000      # time steps of a forward run (60 s at 0.1 ms)
FORWARD_T_MAX = 60.0     # s
MAX_MUJOCO_TIME = 120.0  # s of simulated crossing (about 2 minutes of wall time)


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Shows each option's default (unless it has none to show) and keeps the epilog's
    layout."""

    def _get_help_string(self, action: argparse.Action) -> str:
        h = action.help or ""
        if "%(default)" not in h and action.default not in (None, False, argparse.SUPPRESS) \
                and action.option_strings:
            h += " (default: %(default)s)"
        return h


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # Let "--x-ref -1e3" be a value, as "--x-ref -1000" is (argparse knows no exponents).
        self._negative_number_matcher = re.compile(
            r"^-((\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|inf|infinity|nan)$", re.IGNORECASE)

    def error(self, message: str) -> None:  # one line, exit 2
        cmd = self.prog.removeprefix(PROG).strip()
        raise UsageError(f"{cmd + ': ' if cmd else ''}{message} (see {self.prog} --help)")


def _number(lo: float | None = None, hi: float | None = None, lo_open: bool = False,
            what: str = "") -> object:
    """An argparse type: a finite float within [lo, hi] ((lo, hi] with ``lo_open``)."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number{what}, got {text[:40]!r}") \
                from None
        rng = (f"{'(' if lo_open else '['}{'-inf' if lo is None else f'{lo:g}'}, "
               f"{'inf' if hi is None else f'{hi:g}'}]")
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be a finite number{what} in {rng}, "
                                             f"got {text[:40]!r}")
        if (lo is not None and (v < lo or (lo_open and v == lo))) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"must be in {rng}{what}, got {text[:40]}")
        return v + 0.0  # -0.0 reads as 0.0
    return parse


def _path(text: str) -> str:
    """An argparse type: a non-empty path."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def _count(lo: int, hi: int) -> object:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number, got {text[:40]!r}") \
                from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be from {lo} to {hi}, got {v}")
        return v
    return parse


def _load(args: argparse.Namespace):
    """The model of ``args.rover`` on ``args.terrain`` (default: the reference bump), with its
    route checked."""
    from rover_opt.rover.dynamics import RoverModel

    return RoverModel.from_files(args.rover, args.terrain)


def _route_states(model, step: float, flag: str) -> None:
    """Refuse a step that puts more than MAX_STATES states on the route."""
    lo, hi = model.kin.route(model.theta0)
    n = (hi - lo) / step
    if n > MAX_STATES:
        raise FlagError(flag, f"{step:g} m gives {n:.3g} states over the {hi - lo:.3f} m route; "
                        f"at most {MAX_STATES} (a step of at least {(hi - lo) / MAX_STATES:.2g} m)")


def cmd_inspect(args: argparse.Namespace) -> int:
    import yaml

    from rover_opt.analysis.state import OutsideRoute, inspect_state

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
        _route_states(model, args.step, "--step")
    elif FORWARD_T_MAX / args.dt > MAX_STEPS:
        raise FlagError("--dt", f"{args.dt:g} s gives more than {MAX_STEPS} steps in "
                        f"{FORWARD_T_MAX:g} s; at least {FORWARD_T_MAX / MAX_STEPS:g} s")
    run = run_simulation(model, args.mode, args.out, args.force, args.speed, args.step, args.dt,
                         args.stop_at_first, progress=not args.quiet)
    print(json.dumps(run.summary, indent=2, default=float))
    print(f"wrote {run.folder}/ (series.csv, summary.json, fig8.png, rover.png)",
          file=sys.stderr)
    return 0 if run.success else 1


def cmd_speed_limit(args: argparse.Namespace) -> int:
    from rover_opt.analysis.simulate import speed_limit

    model = _load(args)
    _route_states(model, args.step, "--step")
    sl = speed_limit(model, step=args.step, progress=not args.quiet)
    print(json.dumps(sl.__dict__, indent=2, default=float))
    return 0


def cmd_traverse(args: argparse.Namespace) -> int:
    from rover_opt.analysis.traverse import run_traverse

    model = _load(args)
    _route_states(model, args.step, "--step")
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
    need, mu = s["mu_required"]["optimal"]["max"], s["mu"]
    if need == "inf" or need > mu:
        print(f"{PROG}: the rover cannot cross with μ = {mu:g}: it needs "
              f"{need if need == 'inf' else f'{need:.4g}'} even with a traction controller",
              file=sys.stderr)
        return 1
    return 0


def cmd_climb(args: argparse.Namespace) -> int:
    from rover_opt.analysis.traverse import run_climb
    from rover_opt.rover.description import load_rover

    rover = load_rover(args.rover)
    res = run_climb(rover, mu=args.mu, speed=args.speed, tol=args.tol, upper=args.upper,
                    progress=not (args.quiet or args.json))
    d = res.as_dict()
    if args.json:
        print(json.dumps(d, indent=2))
    else:
        for mode in ("optimal", "equal"):
            v = d[mode]
            more = " (the tallest step tried: at least this)" if v["at_upper_bound"] else ""
            print(f"climb {mode:<8} {v['height_m']:.4f} m = {v['height_over_r']:.3f} r{more}")
        print(f"with mu = {res.mu:g} at {res.speed:g} m/s, {len(res.evaluations)} steps tried")
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from rover_opt.design.study import reasons, run_study

    res = run_study(args.study, out=args.out, force=args.force, quick=args.quick,
                    progress=not args.quiet)
    s = res.summary
    rows = [("metric", "initial", "optimized")] + [
        (k, f"{s['initial'][k]:.4g}", f"{s['optimized'][k]:.4g}") for k in s["initial"]]
    for r in rows:
        print(f"{r[0]:<22}{r[1]:>12}{r[2]:>12}")
    sp = s.get("speed_profile")
    if sp and "constant_speed_same_time" in sp:
        print(f"speed profile: {sp['speed_min_m_s']:.3g}–{sp['speed_max_m_s']:.3g} m/s over "
              f"{s['traversal_time_s']:.4g} s; at the constant {sp['constant_speed_m_s']:.4g} m/s "
              f"of the same time this design takes {sp['constant_speed_same_time']['energy_J']:.4g}"
              f" J")
        tr = sp.get("tracking", {})
        if tr.get("events"):
            ev = "; ".join(f"{e['wheel']} {e['kind']} {e['t0']:.2f}–{e['t1']:.2f} s"
                           for e in tr["events"][:4])
            print(f"{PROG}: warning: the forward run tracking the profile (equal PI corrections "
                  f"on the planned torques) flags {ev}", file=sys.stderr)
    print(f"status: {res.status} (Ipopt: {s['solver_status']}, {s['iterations']} iterations, "
          f"{s['solve_seconds']:.1f} s); wrote {res.folder}/")
    if not res.success:
        print(f"{PROG}: the design is not reported as optimal: "
              + "; ".join(reasons(res.status, s)), file=sys.stderr)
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
    return 0 if res.success else 1


def cmd_check(args: argparse.Namespace) -> int:
    """Check a study, rover or terrain file (told apart by its top-level keys) without solving
    anything; one line on success."""
    from rover_opt.core.config import mapping, read_yaml
    from rover_opt.design.study import check_rover, check_study, check_terrain

    d = mapping(args.file, "<top>", read_yaml(args.file))
    # Keys only one kind has, so that a file missing one (e.g. objective) still gets its
    # loader's "missing" message.
    kind = "compare" if "studies" in d else \
        "study" if {"objective", "design", "rover"} & set(d) else \
        "rover" if {"wheels", "parameters", "points", "bodies"} & set(d) else \
        "terrain" if {"features", "route", "profile", "smoothing"} & set(d) else None
    if kind is None:
        raise ConfigError(args.file, "<top>", "not a study (has objective), a rover (has wheels), "
                          "a terrain (has features or route) or a compare file (has studies)")
    for opt, ok in (("terrain", "rover"), ("rover", "terrain")):
        if getattr(args, opt) is not None and kind != ok:
            raise FlagError(f"--{opt}", f"only for checking a {ok}; {args.file} is a {kind}")
    if kind == "compare":
        from rover_opt.design.compare import load_compare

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
    import io

    from rover_opt.core.runs import atomic_write
    from rover_opt.plots.drawing import parameter_figure
    from rover_opt.rover.description import load_rover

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


def cmd_export_mujoco(args: argparse.Namespace) -> int:
    from rover_opt.core.runs import atomic_write
    from rover_opt.export.mjcf import export_mujoco

    out = _new_file(Path(args.out), (".xml",), args.force)
    model = _load(args)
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
    from rover_opt.core.runs import RunOwner, check_writable
    from rover_opt.export.mujoco_run import import_mujoco, validate_mujoco, write_validation

    import_mujoco()
    model = _load(args)
    R = model.rover
    u = R.drive.speed if args.speed is None else args.speed
    if u > R.drive.top_speed:
        raise FlagError("--speed", f"{u:g} m/s is above the rover's top speed "
                        f"({R.drive.top_speed:g} m/s, drive.top_speed)")
    lo, hi = model.kin.route(model.theta0)
    if (hi - lo) / u > MAX_MUJOCO_TIME:
        raise FlagError("--speed", f"{u:g} m/s takes {(hi - lo) / u:.0f} s over the "
                        f"{hi - lo:.2f} m route; at most {MAX_MUJOCO_TIME:g} s of MuJoCo time "
                        f"(a speed of at least {(hi - lo) / MAX_MUJOCO_TIME:.3g} m/s)")
    out = Path(args.out) if args.out else Path("runs") / f"validate-mujoco-{model.rover.name}"
    check_writable(out, RunOwner("validate-mujoco", model.rover.name), args.force)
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
    from rover_opt.export.animate import animate_mujoco_run, animate_planar, render_mujoco_run

    src = Path(args.source)
    if src.is_dir():
        if (src / "frames.npz").is_file():
            if args.terrain:
                raise FlagError("--terrain", "a validate-mujoco run has its own terrain")
            n = (render_mujoco_run(src, out, fps=args.fps) if args.render
                 else animate_mujoco_run(src, out, fps=args.fps))
        elif (src / "design.yaml").is_file():
            if args.render:
                raise FlagError("--render", "only a validate-mujoco run can be rendered")
            from rover_opt.rover.dynamics import RoverModel
            terrain = args.terrain
            if terrain is None:
                from rover_opt.core.config import read_yaml
                st = read_yaml(src / "study.yaml") if (src / "study.yaml").is_file() else {}
                terrain = st.get("terrain") if isinstance(st, dict) else None
                if not isinstance(terrain, str):
                    raise FlagError("--terrain", f"{src} is a study over several terrains (or "
                                    "names none); give the one to cross")
                terrain = str(src / terrain)  # as a study's paths: relative to its file
            n = animate_planar(RoverModel.from_files(src / "design.yaml", terrain), out,
                               fps=args.fps)
        else:
            raise FlagError("source", f"{src} is neither a validate-mujoco run (frames.npz) "
                            "nor a study run (design.yaml)")
    else:
        if args.render:
            raise FlagError("--render", "only a validate-mujoco run can be rendered")
        n = animate_planar(_load(argparse.Namespace(rover=str(src), terrain=args.terrain)), out,
                           fps=args.fps)
    return n


def cmd_codegen_traction(args: argparse.Namespace) -> int:
    """Generate the traction controller as C into a run folder, build it with cc when there is
    one, and check its torques and status codes against the Python controller."""
    from rover_opt.core.runs import RunOwner, staged_folder
    from rover_opt.export.codegen import build_harness, codegen_traction, compiler, self_check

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


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, formatter_class=_Formatter, epilog=EPILOG,
                description="Rover suspension dynamics and design optimization: Kane's "
                "equations of closed-chain rovers, traction control, and link dimensions "
                "chosen by Ipopt. The model: docs/model.md.")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    p.add_argument("--debug", action="store_true",
                   help="show the traceback of an internal error")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    def command(name: str, help: str, func) -> argparse.ArgumentParser:
        sp = sub.add_parser(name, help=help, description=help, formatter_class=_Formatter,
                            epilog=EPILOG)
        sp.set_defaults(func=func)
        sp.add_argument("--debug", action="store_true", help=argparse.SUPPRESS)
        return sp

    def rover_args(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("rover", help="rover description YAML (e.g. configs/cedra.yaml)")
        sp.add_argument("--terrain", help="terrain YAML (default: the paper's reference bump)")

    def out_args(sp: argparse.ArgumentParser, default: str) -> None:
        sp.add_argument("--out", metavar="DIR", type=_path,
                        help=f"run folder (default: {default})")
        sp.add_argument("--force", action="store_true",
                        help="replace an existing run folder (refused otherwise)")

    def quiet(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--quiet", action="store_true", help="no progress bars or messages")

    sp = command("inspect", "kinematics, eq. 54 terms, ground-force maps and torques at one "
                 "position", cmd_inspect)
    rover_args(sp)
    sp.add_argument("--x-ref", "--x2", dest="x_ref", required=True, metavar="X",
                    type=_number(what=" (m)"),
                    help="contact abscissa of the reference wheel, m, within the route")
    sp.add_argument("--u", type=_number(-MAX_SPEED, MAX_SPEED, what=" (m/s)"),
                    help="speed, m/s (default: the rover's drive speed)")
    sp.add_argument("--json", action="store_true", help="print JSON instead of YAML")

    sp = command("simulate", "inverse or forward dynamics over the route (the paper's Fig. 8)",
                 cmd_simulate)
    rover_args(sp)
    sp.add_argument("--mode", choices=("inverse", "forward"), default="inverse",
                    help="inverse: constant speed, QP and equal torques; forward: equal "
                    "torques from a PI speed controller")
    out_args(sp, "runs/simulate-<rover>-<mode>")
    sp.add_argument("--speed", type=_number(0, MAX_SPEED, lo_open=True, what=" (m/s)"),
                    help="speed, m/s (default: the rover's drive speed)")
    sp.add_argument("--step", type=_number(1e-6, 1.0, what=" (m)"), default=1e-3,
                    help="inverse: spacing of the reference abscissa, m")
    sp.add_argument("--dt", type=_number(1e-6, MAX_DT, what=" (s)"), default=2e-3,
                    help="forward: time step, s")
    sp.add_argument("--stop-at-first", action="store_true",
                    help="forward: stop at the first slip or lift-off")
    quiet(sp)

    sp = command("speed-limit", "the highest speed over the route with equal and with QP "
                 "torques", cmd_speed_limit)
    rover_args(sp)
    sp.add_argument("--step", type=_number(1e-6, 1.0, what=" (m)"), default=5e-3,
                    help="spacing of the reference abscissa, m")
    quiet(sp)

    sp = command("traverse", "the friction the rover needs along a route (μ_req with optimal "
                 "and with equal torques)", cmd_traverse)
    rover_args(sp)
    sp.add_argument("--speed", type=_number(0, MAX_SPEED, what=" (m/s)"), default=0.0,
                    help="constant speed, m/s (0: quasi-static)")
    sp.add_argument("--step", type=_number(1e-5, 1.0, what=" (m)"), default=1e-3,
                    help="spacing of the reference position, m")
    sp.add_argument("--json", action="store_true", help="print the summary as JSON")
    out_args(sp, "none: nothing is written; with a folder, the μ_req profile (CSV), a figure "
             "and the summary")
    quiet(sp)

    sp = command("climb", "the highest sharp step up the rover crosses with μ_req <= μ "
                 "(bisection; optimal and equal torques)", cmd_climb)
    sp.add_argument("rover", help="rover description YAML")
    sp.add_argument("--mu", type=_number(0, 10, lo_open=True), help="friction coefficient "
                    "(default: the rover's)")
    sp.add_argument("--speed", type=_number(0, MAX_SPEED, what=" (m/s)"), default=0.0,
                    help="constant speed, m/s (0: quasi-static)")
    sp.add_argument("--tol", type=_number(1e-5, 0.1, what=" (m)"), default=1e-3,
                    help="bisection tolerance on the height, m")
    sp.add_argument("--upper", type=_number(0, 10, lo_open=True, what=" (m)"),
                    help="the tallest step tried, m (default: 4 wheel radii)")
    sp.add_argument("--json", action="store_true", help="print the result as JSON")
    quiet(sp)

    sp = command("study", "optimize a design (a YAML study) and verify it with the simulator",
                 cmd_study)
    sp.add_argument("study", help="study YAML (e.g. studies/cedra_energy.yaml)")
    out_args(sp, "runs/<study name>")
    sp.add_argument("--quick", action="store_true",
                    help="the study's quick settings (coarser; for CI)")
    quiet(sp)

    sp = command("pareto", "an ε-constraint Pareto front of two objectives (resumable)",
                 cmd_pareto)
    sp.add_argument("study", help="study YAML (its design, constraints and settings)")
    sp.add_argument("--objectives", default="energy,peak_torque", metavar="A,B",
                    help="two of energy, peak_torque, cg_straightness, friction_required")
    sp.add_argument("--points", type=_count(2, 201), default=11,
                    help="points on the front, ends included")
    sp.add_argument("--out", metavar="DIR", type=_path,
                    help="run folder, resumed if it holds this sweep (default: "
                    "runs/pareto-<study>-<a>-<b>)")
    sp.add_argument("--force", action="store_true",
                    help="discard what the run folder holds and start over")
    sp.add_argument("--workers", type=_count(1, 64), default=1, help="parallel processes")
    sp.add_argument("--executor", choices=("pool", "dask"), default="pool",
                    help="pool: local processes; dask: a dask.distributed cluster")
    sp.add_argument("--scheduler", metavar="ADDRESS",
                    help="dask scheduler address (default: a local cluster)")
    sp.add_argument("--csv", metavar="FILE", type=_path,
                    help="also export every stored point to CSV")
    sp.add_argument("--quick", action="store_true", help="the study's quick settings")
    quiet(sp)

    sp = command("compare", "optimize for several objectives and score every design on every "
                 "metric", cmd_compare)
    sp.add_argument("spec", help="compare YAML (e.g. studies/compare_topologies.yaml)")
    out_args(sp, "runs/<name>")
    sp.add_argument("--quick", action="store_true", help="the studies' quick settings and a "
                    "coarser climb tolerance")
    sp.add_argument("--workers", type=_count(1, 64), default=1, help="processes running "
                    "studies and scores side by side (default: %(default)s, in this process)")
    quiet(sp)

    sp = command("check", "check a study, rover or terrain file without solving anything",
                 cmd_check)
    sp.add_argument("file", help="study, rover or terrain YAML (told apart by its keys)")
    sp.add_argument("--terrain", help="for a rover: the terrain to check it on (default: the "
                    "reference bump)")
    sp.add_argument("--rover", help="for a terrain: the rover to check it with (default: the "
                    "repository's configs/cedra.yaml)")

    sp = command("draw", "the rover at rest with every geometric parameter labelled (PNG)",
                 cmd_draw)
    sp.add_argument("rover", help="rover description YAML")
    sp.add_argument("--out", metavar="PNG", type=_path,
                    help="image file (default: <rover>_parameters.png)")
    sp.add_argument("--force", action="store_true", help="replace an existing image")

    mu_flag = dict(type=_number(1e-5, 100),
                   help="MuJoCo's friction coefficient (default: export: the rover's μ; "
                   "validate: μ + 0.2, since the QP drives a wheel's traction to μ·N)")
    sp = command("export-mujoco", "the rover as a 3D MuJoCo model (MJCF): both sides, every "
                 "physical wheel, loops, spring, motors, the terrain extruded", cmd_export_mujoco)
    rover_args(sp)
    sp.add_argument("--out", metavar="XML", type=_path, required=True, help="MJCF file to write")
    sp.add_argument("--force", action="store_true", help="replace an existing file")
    sp.add_argument("--mu", **mu_flag)
    sp.add_argument("--track", type=_number(1e-3, 20, what=" (m)"),
                    help="left-right wheel distance, m (default: the rover's three_d.track, "
                    "else 0.8 x its wheelbase)")

    sp = command("validate-mujoco", "drive the MuJoCo model over the route with the planar "
                 "torques and compare wheel loads, slip, pitch and closure", cmd_validate_mujoco)
    rover_args(sp)
    sp.add_argument("--speed", type=_number(0, 5.0, lo_open=True, what=" (m/s)"),
                    help="drive speed, m/s (default: the rover's)")
    sp.add_argument("--torques", choices=("qp", "equal"), default="qp",
                    help="feed-forward torques: the traction QP's or equal ones")
    sp.add_argument("--mu", **mu_flag)
    out_args(sp, "runs/validate-mujoco-<rover>")
    quiet(sp)

    sp = command("codegen-traction", "the traction controller as plain C for a control "
                 "board (Newton on the closure, eq. 54, the eq. 69 QP), built and checked "
                 "against Python", cmd_codegen_traction)
    rover_args(sp)
    sp.add_argument("--out", metavar="DIR", type=_path, required=True,
                    help="folder for traction.c, traction.h, harness.c, README.md")
    sp.add_argument("--force", action="store_true",
                    help="replace an existing folder that rover-opt made")

    sp = command("animate", "a GIF of a crossing: a rover (planar model), a study run "
                 "(its design) or a validate-mujoco run (MuJoCo over planar)", cmd_animate)
    sp.add_argument("source", type=_path,
                    help="rover YAML, study run folder or validate-mujoco folder")
    sp.add_argument("--terrain", help="terrain YAML (rover or study: default the reference "
                    "bump, or the study's terrain)")
    sp.add_argument("--out", metavar="GIF", type=_path, required=True, help="GIF to write")
    sp.add_argument("--force", action="store_true", help="replace an existing file")
    sp.add_argument("--render", action="store_true",
                    help="validate-mujoco run: render MuJoCo's own 3D view (needs EGL)")
    sp.add_argument("--fps", type=_number(0.5, 60, what=" (frames/s)"), default=12.0,
                    help="frames per second of the crossing's time")
    return p


class _TqdmHandler(logging.Handler):
    """Log lines on stderr that do not break a progress bar."""

    def emit(self, record: logging.LogRecord) -> None:
        from tqdm import tqdm
        try:
            tqdm.write(f"{PROG}: {self.format(record)}", file=sys.stderr)
        except Exception:  # logging must never take a run down
            self.handleError(record)


def _setup_logging(quiet: bool) -> None:
    log = logging.getLogger("rover_opt")
    for h in list(log.handlers):
        if isinstance(h, _TqdmHandler):
            log.removeHandler(h)
    log.addHandler(_TqdmHandler())
    log.setLevel(logging.WARNING if quiet else logging.INFO)
    log.propagate = False


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (see :data:`EXIT_CODES`)."""
    clear_interrupt()
    parser = build_parser()
    debug = "--debug" in (sys.argv[1:] if argv is None else argv)
    try:
        with sigint_flag():
            args = parser.parse_args(argv)
            if args.command is None:
                parser.print_help()
                return 0
            _setup_logging(getattr(args, "quiet", False))
            return int(args.func(args))
    except SystemExit as e:  # --help, --version
        return int(e.code or 0)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except SweepIncomplete as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 1
    except SolverError as e:
        if interrupted():
            print(f"{PROG}: interrupted", file=sys.stderr)
            return 130
        print(f"{PROG}: solver failure: {e}", file=sys.stderr)
        return 3
    except RoverOptError as e:  # ConfigError, AssemblyError, RunFolderExists, UsageError…
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - silence the flush at exit
        return 0
    except OSError as e:  # an --out or --csv that cannot be written, a full disk
        where = f"{e.filename}: " if e.filename else ""
        print(f"{PROG}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except Exception as e:
        if interrupted():
            print(f"{PROG}: interrupted", file=sys.stderr)
            return 130
        if debug:
            traceback.print_exc()
        first = str(e).splitlines()[0] if str(e) else ""
        print(f"{PROG}: internal error: {type(e).__name__}: {first[:300]} (a bug; rerun with "
              "--debug for the traceback and please report it)", file=sys.stderr)
        return 4


if __name__ == "__main__":
    sys.exit(main())
