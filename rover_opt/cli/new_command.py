"""``rover-opt new``: a starting rover file of a shipped topology, scaled to a wheel radius and
a mass (docs/model.md §3.8); :mod:`rover_opt.rover.templates` does the work."""

from __future__ import annotations

import argparse
from pathlib import Path

from rover_opt.cli.commands import _new_file
from rover_opt.core.errors import ArgumentError, FlagError
from rover_opt.core.runs import atomic_write


def cmd_new(args: argparse.Namespace) -> int:
    from rover_opt.rover.templates import scaling, template_text

    out = _new_file(Path(args.out), (".yaml", ".yml"), args.force)
    try:
        text = template_text(args.topology, args.name, args.wheel_radius, args.mass)
    except ArgumentError as e:
        raise FlagError("NAME" if e.name == "name" else e.flag, e.message) from None
    try:
        atomic_write(out, text)
    except OSError as e:
        raise FlagError("--out", f"cannot write {out} ({e.strerror})") from None
    sc = scaling(args.topology, args.wheel_radius, args.mass)
    print(f"wrote {out}: {args.name}, a {args.topology} with wheel radius {sc.wheel_radius:g} m "
          f"and {sc.mass:g} kg; next: rover-opt check {out}, rover-opt draw {out}, "
          f"rover-opt simulate {out}")
    return 0
