"""The steepest slope a rover climbs (docs/model.md §18.3): on soft soil or on rigid ground, with
a traction controller and with equal torques, at a constant speed.

A slope here is a uniform one: the whole rover stands on a straight ramp, far from its foot and
its crest, so the result is the rover's gradeability (what its loads, motors and the ground let
it hold), not the transitions' (``climb`` asks about sharp edges). Each slope tried is a ramp
terrain with the rover's route at its middle; the steepest one crossed is found by bisection on
the angle, assuming that what stops the rover at one slope stops it on every steeper one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rover_opt.analysis.friction import FrictionSolver
from rover_opt.core.compiled import cache_only
from rover_opt.core.util import raise_if_interrupted
from rover_opt.ground.soil import Soil
from rover_opt.ground.terrain_file import terrain_from_dict
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.soil_traction import MODES, SoilTraction, soil_wheel

#: Ramp length, m, and the stretch of the reference position at its middle that is checked.
RAMP_LENGTH = 6.0
CHECKED = (2.9, 3.1)
STATES = 3


@dataclass
class GradeResult:
    """The steepest uniform slope crossed, per controller.

    Attributes
    ----------
    grade_deg : dict
        Controller (``optimal``, ``equal``) → the steepest slope crossed, degrees (0 when not
        even flat ground is: see ``flat``).
    at_upper : dict
        Controller → True when the steepest slope tried was crossed (the grade is at least
        that).
    flat : dict
        Controller → whether flat ground is crossed at all.
    evaluations : list of (angle_deg, {controller: crossed})
        Every slope tried (negative: downhill).
    limited_by : dict
        Controller → what stops it on the next steeper slope: the friction it would need
        (rigid ground), no torques that keep every wheel loaded within the motors (a wheel
        lifting: tip-over, or a motor saturating), or the soil.
    downhill : bool
        The rover drives down the ramp (braking).
    """

    soil: str
    speed: float
    grade_deg: dict[str, float]
    at_upper: dict[str, bool]
    flat: dict[str, bool]
    tol_deg: float
    evaluations: list[tuple[float, dict[str, bool]]] = field(default_factory=list)
    limited_by: dict[str, str | None] = field(default_factory=dict)
    downhill: bool = False

    def as_dict(self) -> dict[str, Any]:
        return {"ground": self.soil, "speed_m_s": self.speed, "tolerance_deg": self.tol_deg,
                "direction": "downhill" if self.downhill else "uphill",
                **{m: {"grade_deg": self.grade_deg[m],
                       "grade_percent": 100 * math.tan(math.radians(self.grade_deg[m])),
                       "at_upper_bound": self.at_upper[m], "crosses_flat": self.flat[m],
                       "limited_by": self.limited_by.get(m)}
                   for m in MODES},
                "slopes_tried": len(self.evaluations)}


def slope_terrain(angle_deg: float) -> dict[str, Any]:
    """A ramp of ``angle_deg`` with the checked stretch at its middle (a terrain mapping)."""
    h = RAMP_LENGTH * math.tan(math.radians(angle_deg))
    d: dict[str, Any] = {"name": f"slope {angle_deg:.3g} deg",
                         "features": [{"type": "ramp", "from": 0.0, "to": RAMP_LENGTH,
                                       "height": h}] if h else [],
                         "route": {"start": CHECKED[0], "end": CHECKED[1]}}
    return d


def crossed(rover: RoverDescription, angle_deg: float, soil: Soil | None, speed: float,
            why: bool = False) -> dict[str, Any]:
    """Whether each controller holds ``speed`` on the slope (negative: downhill): forces
    within every limit at the checked states (soil: slip, loads, motors; rigid: μ_req ≤ μ and
    the motors). With ``why``, what stops each controller that does not (None where it
    holds)."""
    terrain = terrain_from_dict(slope_terrain(angle_deg), "<slope>")
    if soil is not None:
        terrain = dataclasses.replace(terrain, soil=soil, _cache={})
    m = RoverModel(rover, terrain)
    lo, hi = m.kin.route(m.theta0)
    with cache_only():  # one slope tried: its kernels' compile would not pay
        C = m.kin.march(np.linspace(lo, hi, STATES), m.theta0)
        T = m.evaluate_route(C, m.theta0)
    out = {}
    if soil is None:
        opt, eq, _, _ = FrictionSolver(m).route(T, speed)
        mu = rover.ground.mu
        for mode, need in zip(MODES, (opt, eq), strict=True):
            worst = float(np.max(need))
            out[mode] = worst <= mu
            if why:
                out[mode] = None if worst <= mu else (
                    f"friction: it needs μ = {worst:.3g} > {mu:g}" if math.isfinite(worst)
                    else "no torques keep every wheel loaded within the motors (a wheel "
                         "lifts: tip-over, or a motor saturates)")
        return out
    st = SoilTraction(m, soil_wheel(m))
    for mode in MODES:
        ok = all(st.solve(T.at(i), speed, 0.0, (soil,) * m.nw, mode).success
                 for i in range(STATES))
        out[mode] = (None if ok else "the soil: no forces within the slip limit, the loads "
                     "and the motors (traverse --soil says where and why)") if why else ok
    return out


def grade(rover: RoverDescription, soil: Soil | None = None, speed: float | None = None,
          tol_deg: float = 0.25, upper_deg: float = 45.0,
          progress: Callable[[float, dict[str, bool]], None] | None = None,
          downhill: bool = False) -> GradeResult:
    """The steepest uniform slope crossed with each controller (bisection on the angle).

    Parameters
    ----------
    rover : RoverDescription
    soil : Soil, optional
        Soft soil under every wheel (None: rigid ground with the description's μ).
    speed : float, optional
        m/s (default: the description's drive speed).
    tol_deg : float
        Bisection tolerance, degrees.
    upper_deg : float
        The steepest slope tried, degrees (< 60).
    progress : callable, optional
        ``progress(angle_deg, {controller: crossed})`` after every slope tried.
    downhill : bool
        Down the ramp (braking) instead of up.
    """
    if not 0 < upper_deg < 60:
        raise ValueError(f"upper_deg must be in (0, 60), got {upper_deg!r}")
    u = rover.drive.speed if speed is None or speed <= 0 else float(speed)
    evals: list[tuple[float, dict[str, bool]]] = []

    sign = -1.0 if downhill else 1.0

    def test(a: float) -> dict[str, bool]:
        raise_if_interrupted()
        r = crossed(rover, sign * a, soil, u)
        evals.append((a, r))
        if progress is not None:
            progress(a, r)
        return r

    flat, top = test(0.0), test(upper_deg)
    best, at_upper = {}, {}
    for mode in MODES:
        at_upper[mode] = top[mode]
        if not flat[mode] or top[mode]:
            best[mode] = 0.0 if not flat[mode] else upper_deg
            continue
        lo, hi = 0.0, upper_deg
        while hi - lo > tol_deg:
            mid = 0.5 * (lo + hi)
            known = next((r for a, r in evals if a == mid), None)
            ok = (known if known is not None else test(mid))[mode]
            lo, hi = (mid, hi) if ok else (lo, mid)
        best[mode] = lo
    # What stops each controller on the next slope tried (tol_deg steeper).
    limited: dict[str, str | None] = {}
    for mode in MODES:
        if at_upper[mode]:
            limited[mode] = None
            continue
        nxt = 0.0 if not flat[mode] else min(best[mode] + tol_deg, upper_deg)
        raise_if_interrupted()
        limited[mode] = crossed(rover, sign * nxt, soil, u, why=True)[mode]
    name = "rigid" if soil is None else (soil.name or "soil")
    return GradeResult(name, u, best, at_upper, flat, tol_deg, evals, limited, downhill)


__all__ = ["GradeResult", "crossed", "grade", "slope_terrain"]
