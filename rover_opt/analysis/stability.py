"""``rover-opt stability``: static tip-over angles at rest on a flat plane in every direction,
and along a route (docs/model.md §19; the physics in :mod:`rover_opt.rover.stability`)."""

from __future__ import annotations

import contextlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rover_opt.core.runs import RunOwner, staged_folder
from rover_opt.core.util import Progress, raise_if_interrupted
from rover_opt.ground.terrain import FLAT
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.stability import (
    POLAR_DIRECTIONS,
    FreeSideSlope,
    Support,
    rest_loads,
    support,
)
from rover_opt.rover.traction import TractionController

#: The plane's tilt directions named in the output (ψ, rad): facing downhill the plane falls
#: ahead (ψ = 0), facing uphill it rises ahead (the rover tips backwards), and sideways.
DIRECTIONS = {"downhill": 0.0, "right": math.pi / 2, "uphill": math.pi, "left": 1.5 * math.pi}


def pose_angles(s: Support, free: tuple[float, float] | None = None) -> dict[str, Any]:
    """The tip-over angles of one pose, degrees: of the support polygon (the suspension
    locked) per named direction with the edge it tips about, the locked side slope (the lesser
    of left and right) and the least over every direction; with ``free`` (left, right, deg:
    :class:`~rover_opt.rover.stability.FreeSideSlope`) the side slope with the suspension
    free, ``side_slope_deg``."""
    out: dict[str, Any] = {}
    for name, psi in DIRECTIONS.items():
        a, e = s.tipover_angle(psi)
        out[f"{name}_deg"] = math.degrees(a)
        out[f"{name}_edge"] = s.edge_name(s.edges[e]) if e >= 0 else None
    side = "left" if out["left_deg"] <= out["right_deg"] else "right"
    out["side_slope_locked_deg"] = out[f"{side}_deg"]
    out["side_slope_locked_edge"] = out[f"{side}_edge"]
    if free is not None:
        out["side_slope_left_deg"], out["side_slope_right_deg"] = free
        out["side_slope_deg"] = min(free)
    a, e = s.least_tipover_angle()
    out["least_deg"], out["least_edge"] = math.degrees(a), s.edge_name(s.edges[e])
    return out


@dataclass
class StabilityReport:
    """What ``rover-opt stability`` found: the flat pose's angles and polar sweep, and with a
    terrain the angles at every state of its route (``route``, one row per state)."""

    rover: str
    track_m: float
    lateral_m: float
    cg_height_m: float
    flat: dict[str, Any]
    polar_deg: np.ndarray          # (POLAR_DIRECTIONS, 2): ψ and the tip-over angle, deg
    route: pd.DataFrame | None = None
    terrain: str | None = None
    position: str = "x"
    worst: dict[str, Any] = field(default_factory=dict)
    states: np.ndarray | None = None  # the route's coordinates, one row per state

    def as_dict(self) -> dict[str, Any]:
        flat = dict(self.flat)
        standing = flat["least_deg"] > 0
        if not standing:
            # The centre of mass is outside the support polygon: the rover does not stand, so
            # no direction has a tip-over angle (atan(d/h) with d < 0 is no slope it holds).
            flat.update({k: None for k in flat if k.endswith(("_deg", "_edge"))
                         and not k.startswith("least_")})
        d = {"rover": self.rover, "track_m": self.track_m, "lateral_offset_m": self.lateral_m,
             "cg_height_m": self.cg_height_m, "standing": standing, **flat,
             "directions": "downhill: the plane falls ahead of the rover; uphill: it rises "
                           "ahead; left/right: that side lower"}
        if self.route is not None:
            d["route"] = {"terrain": self.terrain, "states": len(self.route), **self.worst}
        return d


def flat_support(rover: RoverDescription, track: float | None = None,
                 lateral: float = 0.0) -> tuple[RoverModel, Support]:
    """The rover at rest on flat ground (its reference wheel at x = 0) and its support."""
    model, c = flat_pose(rover)
    return model, support(model, c, track=track, lateral=lateral)


def flat_pose(rover: RoverDescription) -> tuple[RoverModel, np.ndarray]:
    """The rover on flat ground and its coordinates at rest there (reference wheel at 0)."""
    model = RoverModel(rover, FLAT)
    return model, model.kin.assemble(0.0, model.theta0, model.kin.guess(0.0))


def stability(rover: RoverDescription, terrain: Any = None, track: float | None = None,
              lateral: float = 0.0, step: float = 0.01, progress: bool = False
              ) -> StabilityReport:
    """Tip-over angles of ``rover`` at rest on a flat plane, and at every state of
    ``terrain``'s route (a :class:`~rover_opt.ground.terrain.Terrain`; states ``step`` m apart).

    Raises
    ------
    ValueError
        No track, a wheel standing for more than two, or a linkage that does not assemble.
    """
    fm, c = flat_pose(rover)
    s = support(fm, c, track=track, lateral=lateral)
    flat = pose_angles(s, FreeSideSlope(fm, track, lateral).at(
        c, fm.theta0, rest_loads(fm, c[None, :], fm.theta0)[0]))
    psis = np.linspace(0.0, 2 * math.pi, POLAR_DIRECTIONS, endpoint=False)
    polar = np.array([[math.degrees(p), math.degrees(s.tipover_angle(p)[0])] for p in psis])
    tr = float(np.ptp(s.points[:, 2])) or float(track or 0.0)
    rep = StabilityReport(rover.name, tr, float(lateral), float(s.cg[1]
                          - s.points[:, 1].mean()), flat, polar)
    if terrain is None:
        return rep
    model = RoverModel(rover, terrain)
    lo, hi = model.kin.route(model.theta0)
    xs = np.linspace(lo, hi, max(int(math.ceil((hi - lo) / step)), 1) + 1)
    C = model.kin.march(xs, model.theta0)
    rows = []
    free = FreeSideSlope(model, track, lateral)
    # The loads at rest at each state: the traction QP's least-loss torques at u = 0 (on a
    # slope of the profile they must hold the rover; on flat ground they are zero).
    loads = TractionController(model).solve_route(model.evaluate_route(C, model.theta0),
                                                  np.zeros(len(xs)), np.zeros(len(xs))).N
    bar = Progress(len(xs), "stability", enabled=progress)
    try:
        for i, x in enumerate(xs):
            raise_if_interrupted()
            sp = support(model, C[i], track=track, lateral=lateral)
            rows.append({model.kin.position_name: float(x),
                         **pose_angles(sp, free.at(C[i], model.theta0, loads[i]))})
            bar(i + 1)
    finally:
        bar.close()
    df = pd.DataFrame(rows)
    worst = {}
    for k in ("side_slope_deg", "side_slope_locked_deg", "uphill_deg", "downhill_deg",
              "least_deg"):
        i = int(df[k].idxmin())
        worst[k] = {"value": float(df[k].iloc[i]), "at": float(xs[i])}
    rep.route, rep.terrain, rep.position, rep.worst, rep.states = df, terrain.name, \
        model.kin.position_name, worst, C
    return rep


def run_stability(rover: RoverDescription, terrain: Any = None, track: float | None = None,
                  lateral: float = 0.0, step: float = 0.01, out: str | Path | None = None,
                  force: bool = False, progress: bool = False) -> StabilityReport:
    """:func:`stability`, and with ``out`` a run folder (written whole or not at all):
    ``summary.json``, ``polar.png`` (the flat pose's tip-over angle in every direction) and,
    with a terrain, ``stability.csv`` and ``stability.png`` (the angles along the route, the
    rover drawn where the least is)."""
    final = Path(out) if out is not None else None
    stage = staged_folder(final, RunOwner("stability", rover.name), force) \
        if final is not None else contextlib.nullcontext(None)
    with stage as tmp:
        rep = stability(rover, terrain, track, lateral, step, progress)
        if tmp is not None:
            (tmp / "summary.json").write_text(json.dumps(rep.as_dict(), indent=2,
                                                         allow_nan=False))
            from rover_opt.plots.stability import polar_figure, route_figure

            polar_figure(rep, tmp / "polar.png")
            if rep.route is not None:
                rep.route.to_csv(tmp / "stability.csv", index=False)
                route_figure(rep, RoverModel(rover, terrain), tmp / "stability.png")
    return rep


__all__ = ["DIRECTIONS", "StabilityReport", "flat_pose", "flat_support", "pose_angles",
           "run_stability", "stability"]
