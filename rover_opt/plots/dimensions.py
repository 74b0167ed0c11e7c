"""The dimensions of a parameter drawing: a rover's rest pose and the two legs of every point
written as an offset (geometry only, no matplotlib; drawn by :mod:`rover_opt.plots.drawing`).

Every point of a description written as ``[base, angle, [dx, dy]]`` is
``base + Λ(angle)·[dx, dy]``: the sum of two legs in the frame of the body that carries the
point, first Λ(angle)·[dx, 0] along the body's x-axis, then Λ(angle)·[0, dy] along its y-axis,
each labelled with the expression text of the description (``l2``, ``-l1``, …).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rover_opt.core.expr import evaluate, names_in
from rover_opt.ground.terrain import FLAT
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.kinematics import Kinematics


@dataclass(frozen=True)
class Leg:
    """One leg of a point's offset, in world coordinates at the drawn pose.

    Attributes
    ----------
    point : str
        The point the offset defines.
    label : str
        The expression text of the offset component (``"l2"``, ``"-l1"``, ``"0.5*l3"``).
    start, end : ndarray
        World positions (m) where the leg starts and ends; ``end - start`` is
        Λ(angle)·[dx, 0] for the x-leg and Λ(angle)·[0, dy] for the y-leg.
    base : str
        The point the offset starts from.
    frame : str or None
        The angle (body frame) the offset is written in; None for a world offset.
    axis : str
        ``"x"`` or ``"y"``: the body axis the leg runs along.
    value : float
        The signed component dx or dy, m.
    """

    point: str
    label: str
    start: np.ndarray
    end: np.ndarray
    base: str = ""
    frame: str | None = None
    axis: str = "x"
    value: float = 0.0

    @property
    def length(self) -> float:
        """|end − start|, m."""
        return float(np.linalg.norm(self.end - self.start))


# Only the description's fields and Kinematics(...).assemble/.positions are used, so that the
# drawing does not depend on the internals of the kinematics.

def _theta(rover: RoverDescription) -> np.ndarray:
    return np.array(list(rover.parameters.values()), dtype=float)


def rest_pose(rover: RoverDescription) -> tuple[Kinematics, np.ndarray, np.ndarray]:
    """The rover assembled at rest on flat ground, its rearmost wheel touching at x = 0.

    The wheels start from the description's ``x_guess`` spacing and the angles from its
    rest values; Newton assembly (on the branch of that guess) then makes the pose exact.

    Parameters
    ----------
    rover : RoverDescription

    Returns
    -------
    kin : Kinematics
        The rover on :data:`rover_opt.ground.terrain.FLAT`.
    c : ndarray
        Coordinates ``[x_1 … x_nw (m), angles (rad)]``.
    theta : ndarray
        The description's parameter values, in its order.

    Raises
    ------
    AssemblyError
        If the linkage cannot be closed near the rest guess.
    """
    kin = Kinematics(rover, FLAT)
    theta = _theta(rover)
    nw = len(rover.wheels)
    ref = [w.name for w in rover.wheels].index(rover.reference_wheel)
    xg = [w.x_guess for w in rover.wheels]
    c = kin.assemble(xg[ref] - min(xg), theta)
    # Flat ground is translation invariant: shift so that the rearmost contact is at x = 0.
    shift = float(c[:nw].min())
    guess = c.copy()
    guess[:nw] -= shift
    c = kin.assemble(float(c[ref]) - shift, theta, guess)
    return kin, c, theta


def rotation(a: float) -> np.ndarray:
    """Λ(a): the rotation by the angle ``a`` (rad), a 2 × 2 matrix."""
    ca, sa = math.cos(a), math.sin(a)
    return np.array([[ca, -sa], [sa, ca]])


def _is_parameter(expr: str | float) -> bool:
    return isinstance(expr, str) and bool(names_in(expr) - {"pi"})


def dimension_legs(rover: RoverDescription, kin: Kinematics, c: np.ndarray,
                   theta: np.ndarray) -> list[Leg]:
    """The two legs of every point defined by an offset, at the pose ``c``.

    For ``P: [base, angle, [dx, dy]]`` the x-leg runs from ``base`` to
    ``base + Λ(angle)·[dx, 0]`` and the y-leg from there to the point. A leg whose component
    is a constant zero is left out; a leg whose expression names a parameter is kept even
    when its length is zero (CEDRA's ``-l15`` at the reference), so that every geometric
    parameter appears. ``{mid: [a, b]}`` points have no legs.

    Parameters
    ----------
    rover : RoverDescription
    kin : Kinematics
        Kinematics of ``rover`` (any terrain).
    c : ndarray
        Assembled coordinates ``[x_1 … x_nw (m), angles (rad)]``.
    theta : ndarray
        Parameter values in the description's order.

    Returns
    -------
    list of Leg
        In the order of ``rover.points``, x-leg before y-leg.
    """
    P = kin.positions(c, theta)
    env: dict[str, float] = {n: float(theta[i]) for i, n in enumerate(rover.parameters)}
    nw = len(rover.wheels)
    angle_of = {a: float(c[nw + i]) for i, a in enumerate(rover.angles)}
    legs: list[Leg] = []
    for name, d in rover.points.items():
        if d.mid:
            continue
        Lam = rotation(angle_of[d.angle]) if d.angle else np.eye(2)
        start = np.asarray(P[d.base], dtype=float)
        for k, axis in enumerate(("x", "y")):
            expr = d.offset[k]
            v = float(evaluate(expr, env))
            if v == 0.0 and not _is_parameter(expr):
                continue
            e = np.zeros(2)
            e[k] = v
            end = start + Lam @ e
            label = expr if isinstance(expr, str) else f"{v:g}"
            legs.append(Leg(name, label, start, end, d.base, d.angle, axis, v))
            start = end
    return legs


__all__ = ["Leg", "dimension_legs", "rest_pose", "rotation"]
