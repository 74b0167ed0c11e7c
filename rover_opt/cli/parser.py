"""The argument parser: one subcommand per command, every option with its help, its default
and a type that checks its value (:mod:`.flags`)."""

from __future__ import annotations

import argparse
import re

from rover_opt.cli import commands as C
from rover_opt.cli import new_command as NC
from rover_opt.cli import soil_commands as SC
from rover_opt.cli import stability_command as ST
from rover_opt.cli.flags import EPILOG, MAX_DT, MAX_SPEED, PROG, count, nonempty, number
from rover_opt.core.errors import UsageError
from rover_opt.core.version import __version__
from rover_opt.rover.templates import MASS_RANGE, RADIUS_RANGE, TOPOLOGIES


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
        sp.add_argument("--out", metavar="DIR", type=nonempty,
                        help=f"run folder (default: {default})")
        sp.add_argument("--force", action="store_true",
                        help="replace an existing run folder (refused otherwise)")

    def quiet(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--quiet", action="store_true", help="no progress bars or messages")

    sp = command("inspect", "kinematics, eq. 54 terms, ground-force maps, torques and pin "
                 "forces at one position", C.cmd_inspect)
    rover_args(sp)
    sp.add_argument("--x-ref", "--x2", dest="x_ref", required=True, metavar="X",
                    type=number(what=" (m)"),
                    help="contact abscissa of the reference wheel, m, within the route")
    sp.add_argument("--u", type=number(-MAX_SPEED, MAX_SPEED, what=" (m/s)"),
                    help="speed, m/s (default: the rover's drive speed)")
    sp.add_argument("--json", action="store_true", help="print JSON instead of YAML")

    sp = command("simulate", "inverse or forward dynamics over the route (the paper's Fig. 8)",
                 C.cmd_simulate)
    rover_args(sp)
    sp.add_argument("--mode", choices=("inverse", "forward"), default="inverse",
                    help="inverse: constant speed, QP and equal torques; forward: equal "
                    "torques from a PI speed controller")
    out_args(sp, "runs/simulate-<rover>-<mode>")
    sp.add_argument("--speed", type=number(0, MAX_SPEED, lo_open=True, what=" (m/s)"),
                    help="speed, m/s (default: the rover's drive speed)")
    sp.add_argument("--step", type=number(1e-6, 1.0, what=" (m)"), default=1e-3,
                    help="inverse: spacing of the reference abscissa, m")
    sp.add_argument("--dt", type=number(1e-6, MAX_DT, what=" (s)"), default=2e-3,
                    help="forward: time step, s")
    sp.add_argument("--stop-at-first", action="store_true",
                    help="forward: stop at the first slip or lift-off")
    quiet(sp)

    sp = command("speed-limit", "the highest speed over the route with equal and with QP "
                 "torques", C.cmd_speed_limit)
    rover_args(sp)
    sp.add_argument("--step", type=number(1e-6, 1.0, what=" (m)"), default=5e-3,
                    help="spacing of the reference abscissa, m")
    quiet(sp)

    sp = command("traverse", "the friction the rover needs along a route (μ_req with optimal "
                 "and with equal torques); on soft soil, each wheel's slip, sinkage and "
                 "drawbar-pull margin", C.cmd_traverse)
    rover_args(sp)
    sp.add_argument("--speed", type=number(0, MAX_SPEED, what=" (m/s)"), default=0.0,
                    help="constant speed, m/s (0: quasi-static; on soil: the rover's drive "
                    "speed)")
    sp.add_argument("--step", type=number(1e-5, 1.0, what=" (m)"), default=None,
                    help="spacing of the reference position, m (default 0.001; on soil 0.01)")
    sp.add_argument("--soil", metavar="NAME|FILE", type=nonempty, default=None,
                    help="soft soil everywhere: a preset's name or a YAML file holding a soil: "
                    "mapping (default: the terrain's own soil:, if any); needs wheel.width")
    sp.add_argument("--json", action="store_true", help="print the summary as JSON")
    out_args(sp, "none: nothing is written; with a folder, the μ_req profile (CSV), a figure "
             "and the summary")
    quiet(sp)

    sp = command("climb", "the highest sharp step up the rover crosses with μ_req <= μ "
                 "(bisection; optimal and equal torques)", C.cmd_climb)
    sp.add_argument("rover", help="rover description YAML")
    sp.add_argument("--mu", type=number(0, 10, lo_open=True), help="friction coefficient "
                    "(default: the rover's)")
    sp.add_argument("--speed", type=number(0, MAX_SPEED, what=" (m/s)"), default=0.0,
                    help="constant speed, m/s (0: quasi-static)")
    sp.add_argument("--tol", type=number(1e-5, 0.1, what=" (m)"), default=1e-3,
                    help="bisection tolerance on the height, m")
    sp.add_argument("--upper", type=number(0, 10, lo_open=True, what=" (m)"),
                    help="the tallest step tried, m (default: 4 wheel radii)")
    sp.add_argument("--json", action="store_true", help="print the result as JSON")
    quiet(sp)

    sp = command("grade", "the steepest uniform slope the rover climbs at its speed, on soft "
                 "soil or rigid ground (bisection; optimal and equal torques)", SC.cmd_grade)
    sp.add_argument("rover", help="rover description YAML")
    sp.add_argument("--soil", metavar="NAME|FILE", type=nonempty, default=None,
                    help="soft soil (a preset's name or a YAML file holding a soil: mapping); "
                    "default: rigid ground with the rover's μ")
    sp.add_argument("--speed", type=number(0, MAX_SPEED, lo_open=True, what=" (m/s)"),
                    default=None, help="constant speed, m/s (default: the rover's drive speed)")
    sp.add_argument("--tol", type=number(0.01, 5.0, what=" (deg)"), default=0.25,
                    help="bisection tolerance on the angle, degrees")
    sp.add_argument("--upper", type=number(0, 59, lo_open=True, what=" (deg)"), default=45.0,
                    help="the steepest slope tried, degrees")
    sp.add_argument("--downhill", action="store_true",
                    help="down the ramp, braking (default: up it)")
    sp.add_argument("--mu", type=number(0, 10, lo_open=True), default=None,
                    help="friction coefficient of the rigid ground (default: the rover's)")
    sp.add_argument("--json", action="store_true", help="print the result as JSON")
    quiet(sp)

    sp = command("stability", "static tip-over angles: at rest on a flat plane in every "
                 "direction, and along a terrain's route", ST.cmd_stability)
    sp.add_argument("rover", help="rover description YAML")
    sp.add_argument("--terrain", metavar="FILE", type=nonempty, default=None,
                    help="also every state of this terrain's route")
    sp.add_argument("--track", type=number(0, 20, lo_open=True, what=" (m)"), default=None,
                    help="left-right distance of the wheel pairs, m (default: three_d.track)")
    sp.add_argument("--lateral", type=number(-10, 10, what=" (m)"), default=0.0,
                    help="centre of mass to the right of the centre line, m (default 0)")
    sp.add_argument("--step", type=number(1e-4, 1.0, what=" (m)"), default=0.01,
                    help="spacing of the route's states, m")
    sp.add_argument("--json", action="store_true", help="print the result as JSON")
    out_args(sp, "no folder")
    quiet(sp)

    sp = command("study", "optimize a design (a YAML study) and verify it with the simulator",
                 C.cmd_study)
    sp.add_argument("study", help="study YAML (e.g. studies/cedra_energy.yaml)")
    out_args(sp, "runs/<study name>")
    sp.add_argument("--quick", action="store_true",
                    help="the study's quick settings (coarser; for CI)")
    quiet(sp)

    sp = command("pareto", "an ε-constraint Pareto front of two objectives (resumable)",
                 C.cmd_pareto)
    sp.add_argument("study", help="study YAML (its design, constraints and settings)")
    sp.add_argument("--objectives", default="energy,peak_torque", metavar="A,B",
                    help="two of energy, peak_torque, cg_straightness, friction_required, "
                         "traversal_time, battery_energy, mass; on soil also sinkage, slip, "
                         "drawbar_margin")
    sp.add_argument("--points", type=count(2, 201), default=11,
                    help="points on the front, ends included")
    sp.add_argument("--out", metavar="DIR", type=nonempty,
                    help="run folder, resumed if it holds this sweep (default: "
                    "runs/pareto-<study>-<a>-<b>)")
    sp.add_argument("--force", action="store_true",
                    help="discard what the run folder holds and start over")
    sp.add_argument("--workers", type=count(1, 64), default=1, help="parallel processes")
    sp.add_argument("--executor", choices=("pool", "dask"), default="pool",
                    help="pool: local processes; dask: a dask.distributed cluster")
    sp.add_argument("--scheduler", metavar="ADDRESS",
                    help="dask scheduler address (default: a local cluster)")
    sp.add_argument("--csv", metavar="FILE", type=nonempty,
                    help="also export every stored point to CSV")
    sp.add_argument("--quick", action="store_true", help="the study's quick settings")
    quiet(sp)

    sp = command("compare", "optimize for several objectives and score every design on every "
                 "metric", C.cmd_compare)
    sp.add_argument("spec", help="compare YAML (e.g. studies/compare_topologies.yaml)")
    out_args(sp, "runs/<name>")
    sp.add_argument("--quick", action="store_true", help="the studies' quick settings and a "
                    "coarser climb tolerance")
    sp.add_argument("--workers", type=count(1, 64), default=1, help="processes running "
                    "studies and scores side by side (default: %(default)s, in this process)")
    quiet(sp)

    sp = command("check", "check a study, rover or terrain file without solving anything",
                 C.cmd_check)
    sp.add_argument("file", help="study, rover or terrain YAML (told apart by its keys)")
    sp.add_argument("--terrain", help="for a rover: the terrain to check it on (default: the "
                    "reference bump)")
    sp.add_argument("--rover", help="for a terrain: the rover to check it with (default: the "
                    "repository's configs/cedra.yaml)")

    sp = command("new", "a starting rover file of a shipped topology, scaled to a wheel "
                 "radius and a mass, that checks, draws and simulates", NC.cmd_new)
    sp.add_argument("name", metavar="NAME", help="the rover's name (letters, digits, spaces "
                    "and . _ + -)")
    sp.add_argument("--topology", required=True, choices=tuple(TOPOLOGIES),
                    help="rocker-bogie (configs/rocker_bogie.yaml), shrimp (configs/cedra.yaml) "
                    "or four-wheel-bogie (a rigid front axle and a rear bogie)")
    sp.add_argument("--wheel-radius", metavar="R", type=number(*RADIUS_RANGE, what=" (m)"),
                    help="wheel radius, m; every length scales with it (default: 0.10)")
    sp.add_argument("--mass", metavar="M", type=number(*MASS_RANGE, what=" (kg)"),
                    help="total mass, kg; every mass scales with it (default: 32, "
                    "four-wheel-bogie 20)")
    sp.add_argument("--out", metavar="FILE", type=nonempty, required=True,
                    help="rover file to write (.yaml)")
    sp.add_argument("--force", action="store_true", help="replace an existing file")

    sp = command("draw", "the rover at rest with every geometric parameter labelled (PNG)",
                 C.cmd_draw)
    sp.add_argument("rover", help="rover description YAML")
    sp.add_argument("--out", metavar="PNG", type=nonempty,
                    help="image file (default: <rover>_parameters.png)")
    sp.add_argument("--force", action="store_true", help="replace an existing image")

    mu_flag = dict(type=number(1e-5, 100),
                   help="MuJoCo's friction coefficient (default: export: the rover's μ; "
                   "validate: μ + 0.2, since the QP drives a wheel's traction to μ·N)")
    sp = command("export-mujoco", "the rover as a 3D MuJoCo model (MJCF): both sides, every "
                 "physical wheel, loops, spring, motors, the terrain extruded", C.cmd_export_mujoco)
    rover_args(sp)
    sp.add_argument("--out", metavar="XML", type=nonempty, required=True, help="MJCF file to write")
    sp.add_argument("--force", action="store_true", help="replace an existing file")
    sp.add_argument("--mu", **mu_flag)
    sp.add_argument("--track", type=number(1e-3, 20, what=" (m)"),
                    help="left-right wheel distance, m (default: the rover's three_d.track, "
                    "else 0.8 x its wheelbase)")

    sp = command("validate-mujoco", "drive the MuJoCo model over the route with the planar "
                 "torques and compare wheel loads, slip, pitch and closure", C.cmd_validate_mujoco)
    rover_args(sp)
    sp.add_argument("--speed", type=number(0, 5.0, lo_open=True, what=" (m/s)"),
                    help="drive speed, m/s (default: the rover's)")
    sp.add_argument("--torques", choices=("qp", "equal"), default="qp",
                    help="feed-forward torques: the traction QP's or equal ones")
    sp.add_argument("--mu", **mu_flag)
    out_args(sp, "runs/validate-mujoco-<rover>")
    quiet(sp)

    sp = command("codegen-traction", "the traction controller as plain C for a control "
                 "board (Newton on the closure, eq. 54, the eq. 69 QP), built and checked "
                 "against Python", C.cmd_codegen_traction)
    rover_args(sp)
    sp.add_argument("--out", metavar="DIR", type=nonempty, required=True,
                    help="folder for traction.c, traction.h, harness.c, README.md")
    sp.add_argument("--force", action="store_true",
                    help="replace an existing folder that rover-opt made")

    sp = command("soil-wheel", "one rigid wheel in soft soil (Wong-Reece): drawbar pull, "
                 "torque and sinkage against slip", SC.cmd_soil_wheel)
    sp.add_argument("--soil", required=True, metavar="NAME|FILE", type=nonempty,
                    help="a soil preset's name (an unknown name lists them) or a YAML file "
                    "holding a soil: mapping")
    sp.add_argument("--radius", required=True, type=number(0, 5, lo_open=True, what=" (m)"),
                    help="wheel radius, m")
    sp.add_argument("--width", required=True, type=number(0, 5, lo_open=True, what=" (m)"),
                    help="wheel width, m")
    sp.add_argument("--load", required=True, type=number(0, 1e6, lo_open=True, what=" (N)"),
                    help="vertical load on the wheel, N")
    sp.add_argument("--slip", default="0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8", metavar="S,S,...",
                    help="slips in (-1, 1), comma-separated: driving > 0, braking < 0, e.g. "
                    "--slip -0.2,0,0.2")
    sp.add_argument("--grousers", metavar="N,H",
                    help="grouser count and height (m); the soil then shears at their tips")
    sp.add_argument("--json", action="store_true", help="print the results as JSON")
    out_args(sp, "none: nothing is written; with a folder, soil_wheel.csv and soil_wheel.png")

    sp = command("animate", "a GIF of a crossing: a rover (planar model), a study run "
                 "(its design) or a validate-mujoco run (MuJoCo over planar)", C.cmd_animate)
    sp.add_argument("source", type=nonempty,
                    help="rover YAML, study run folder or validate-mujoco folder")
    sp.add_argument("--terrain", help="terrain YAML (rover or study: default the reference "
                    "bump, or the study's terrain)")
    sp.add_argument("--out", metavar="GIF", type=nonempty, required=True, help="GIF to write")
    sp.add_argument("--force", action="store_true", help="replace an existing file")
    sp.add_argument("--render", action="store_true",
                    help="validate-mujoco run: render MuJoCo's own 3D view (needs EGL)")
    sp.add_argument("--fps", type=number(0.5, 60, what=" (frames/s)"), default=12.0,
                    help="frames per second of the crossing's time")
    return p
