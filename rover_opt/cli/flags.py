"""The CLI's shared vocabulary: the program name, the exit codes, the limits of its flags and
the argparse types that check a flag's value."""

from __future__ import annotations

import argparse
import math
from typing import Any

from rover_opt.core.errors import FlagError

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


def number(lo: float | None = None, hi: float | None = None, lo_open: bool = False,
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
            within = "" if lo is None and hi is None else f" in {rng}"  # not "[-inf, inf]"
            raise argparse.ArgumentTypeError(f"must be a finite number{what}{within}, "
                                             f"got {text[:40]!r}")
        if (lo is not None and (v < lo or (lo_open and v == lo))) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"must be in {rng}{what}, got {text[:40]}")
        return v + 0.0  # -0.0 reads as 0.0
    return parse


def nonempty(text: str) -> str:
    """An argparse type: a non-empty path."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def count(lo: int, hi: int) -> object:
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


def route_states(model: Any, step: float, flag: str, limit: int = MAX_STATES,
                 where: str = "", cost: str = "") -> None:
    """Refuse a ``step`` (m) that puts more than ``limit`` states on the model's route, with
    ``where`` and ``cost`` in the message (e.g. "on soil ", "about 40 ms each; ")."""
    lo, hi = model.kin.route(model.theta0)
    n = (hi - lo) / step
    if n > limit:
        raise FlagError(flag, f"{step:g} m gives {n:.3g} states over the {hi - lo:.3f} m route; "
                        f"{where}at most {limit} ({cost}a step of at least "
                        f"{(hi - lo) / limit:.2g} m)")


def top_speed(rover: Any, speed: float | None) -> None:
    """Refuse a ``--speed`` (m/s) above the rover's ``drive.top_speed`` (None: not given)."""
    if speed is not None and speed > rover.drive.top_speed:
        raise FlagError("--speed", f"{speed:g} m/s is above the rover's top speed "
                        f"({rover.drive.top_speed:g} m/s, drive.top_speed)")
