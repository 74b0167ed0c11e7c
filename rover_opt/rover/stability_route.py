"""Tip-over angles at every state of a route at once (docs/model.md §19): the per-state
formulas of :mod:`rover_opt.rover.stability`, vectorized over the states.

The support polygon of one state is checked against every other (all contacts on the inner
side of its edges, its corners strictly convex): where it holds, the moments about its edges
are computed for all those states by numpy; elsewhere each state gets its own hull. The free
side slope's small LP has a closed form where the sided motions leave one direction of the
pairs' load shifts (CEDRA, the rocker-bogie); with more, the LPs go through HiGHS one by one.
Under ``use_kernels(False)`` every state goes through the per-state code.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rover_opt.core.compiled import kernels_on
from rover_opt.rover.dynamics import GRAVITY
from rover_opt.rover.stability import FreeSideSlope, _hull, _support, _track, rest_loads

if TYPE_CHECKING:
    from rover_opt.rover.dynamics import RoverModel

KEYS = ("side_slope", "side_slope_locked", "uphill", "downhill", "least")


def route_tipover(model: RoverModel, C: np.ndarray, theta: np.ndarray,
                  track: float | None = None, lateral: float = 0.0,
                  N0: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The tip-over angles (deg) at every state ``C`` (n, nc) of a route: ``side_slope`` with
    the suspension free (:class:`~rover_opt.rover.stability.FreeSideSlope`, the lesser side;
    ``N0`` (n, nw): the planar normal forces, N, default those of zero torques), and of the
    support polygon (the suspension locked) ``side_slope_locked``, ``uphill``, ``downhill``
    and ``least``; NaN everywhere for a rover without a track (no ``three_d.track`` and none
    given)."""
    n = len(C)
    if track is None and model.rover.three_d.track is None:
        return {k: np.full(n, math.nan) for k in KEYS}
    tr = _track(model, track)
    nw = model.nw
    ground = np.asarray(model.kin.contact_fun.map(n)(c=C.T, theta=theta)["ground"], float)
    ground = ground.reshape(2, n, nw).transpose(1, 2, 0)  # (n, nw, 2)
    cgm = model.cg.map(n)(c=C.T, theta=theta)
    cg, mass = np.asarray(cgm["cg"], float).T, np.asarray(cgm["mass"], float).ravel()
    if N0 is None:
        N0 = rest_loads(model, C, theta)
    N0 = np.asarray(N0, float)
    free = FreeSideSlope(model, tr, lateral)
    if not kernels_on():
        return _per_state(model, free, C, theta, ground, cg, mass, tr, lateral, N0)
    first = _support(model, ground[0].T, cg[0], float(mass[0]), tr, lateral)
    P = _points(ground, first.origin, tr)
    c3 = np.column_stack([cg[:, 0], cg[:, 1], np.full(n, float(lateral))])
    out = {k: np.empty(n) for k in KEYS}
    for hull, rows in _hulls(P[:, :, [0, 2]], list(first.hull)):
        _locked_angles(P[rows], c3[rows], hull, out, rows)
    out["side_slope"] = np.minimum(*side_slopes(free, C, theta, N0, ground, cg, mass))
    return out


def _points(ground: np.ndarray, origin: tuple[tuple[int, int], ...], tr: float) -> np.ndarray:
    """Contact points (n, k, 3) of the physical wheels in the order of a Support's points."""
    j = np.array([o[0] for o in origin])
    side = np.array([o[1] for o in origin], float)
    n = len(ground)
    return np.stack([ground[:, j, 0], ground[:, j, 1], np.broadcast_to(side * tr / 2,
                                                                       (n, len(j)))], axis=2)


def _hulls(xz: np.ndarray, cand: list[int]) -> list[tuple[list[int], np.ndarray]]:
    """(hull, states) groups: the states where ``cand`` is the convex hull of ``xz``
    (n, k, 2), then each other state with its own."""
    cand_ccw = _ccw(xz[0], cand)
    ok = _is_hull(xz, cand_ccw)
    groups = [(cand_ccw, np.flatnonzero(ok))] if ok.any() else []
    for i in np.flatnonzero(~ok):
        groups.append((_hull(xz[i]), np.array([i])))
    return groups


def _ccw(xz: np.ndarray, hull: list[int]) -> list[int]:
    """``hull`` counter-clockwise in (x, z) (the order of the monotone chain)."""
    p = xz[hull]
    area = np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    return hull if area > 0 else hull[::-1]


def _is_hull(xz: np.ndarray, hull: list[int]) -> np.ndarray:
    """Per state: every point on or inside the counter-clockwise polygon ``hull`` and every
    corner strictly convex (the monotone chain's tolerance, 1e-12)."""
    h = np.array(hull)
    a, b = xz[:, h], xz[:, np.roll(h, -1)]
    e = b - a                                             # (n, m, 2)
    rel = xz[:, None, :, :] - a[:, :, None, :]            # (n, m, k, 2)
    side = e[:, :, None, 0] * rel[..., 1] - e[:, :, None, 1] * rel[..., 0]
    en = np.roll(e, -1, axis=1)
    turn = e[..., 0] * en[..., 1] - e[..., 1] * en[..., 0]
    return np.all(side >= -1e-12, axis=(1, 2)) & np.all(turn > 1e-12, axis=1)


def _locked_angles(P: np.ndarray, cg: np.ndarray, hull: list[int], out: dict,
                   rows: np.ndarray) -> None:
    """Support-polygon angles (deg) of states ``rows`` (points ``P``, centres ``cg``) about
    the edges of ``hull``: :meth:`Support.tipover_angle` and :meth:`least_tipover_angle`."""
    h = np.array(hull)
    p, q = P[:, h], P[:, np.roll(h, -1)]
    axis = (q - p) / np.linalg.norm(q - p, axis=2, keepdims=True)
    W = np.cross(axis, cg[:, None, :] - p)                 # (n, m, 3)
    A = -W[..., 1]
    sign = np.where(A.sum(axis=1) < 0, -1.0, 1.0)[:, None]  # restoring moments positive
    A, W = A * sign, W * sign[..., None]
    horiz = np.hypot(W[..., 0], W[..., 2])
    least = np.arctan2(A, horiz)

    def toward(psi: float) -> np.ndarray:
        B = W @ np.array([math.cos(psi), 0.0, math.sin(psi)])
        ang = np.where(B < 0, np.arctan2(A, -np.minimum(B, 0.0)), math.pi / 2)
        return np.degrees(np.where(A <= 0, least, ang).min(axis=1))

    out["side_slope_locked"][rows] = np.minimum(toward(1.5 * math.pi), toward(0.5 * math.pi))
    out["uphill"][rows] = toward(math.pi)
    out["downhill"][rows] = toward(0.0)
    out["least"][rows] = np.degrees(least.min(axis=1))


def side_slopes(free: FreeSideSlope, C: np.ndarray, theta: np.ndarray, N0: np.ndarray,
                ground: np.ndarray, cg: np.ndarray, mass: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`FreeSideSlope.at` at every state: (left, right) side slopes, deg."""
    n, pairs = len(C), free.pairs
    cap = np.maximum(N0[:, pairs], 0.0) / 2
    share = np.zeros(n)
    if pairs:
        for i, w in enumerate(free.works(C, theta)):
            share[i] = _roll_share(free, w, cap[i])
    return free.slopes(share, GRAVITY * mass, free.height(cg[:, 1], N0, ground[:, :, 1]))


def _roll_share(free: FreeSideSlope, work: np.ndarray, cap: np.ndarray) -> float:
    """max Σ ΔN over work·ΔN = 0, |ΔN_j| ≤ cap_j: in closed form where the motions leave one
    direction z of ΔN (ΔN = t·z, |t| ≤ min cap_j/|z_j|), else the LP."""
    npair = len(cap)
    if work.shape[0] == 0:
        return float(cap.sum())
    _, sv, Vt = np.linalg.svd(work)
    rank = int(np.sum(sv > 1e-9 * max(float(sv.max()), 1.0)))
    if rank == npair:
        return 0.0
    if rank == npair - 1:
        z = Vt[-1]
        big = np.abs(z) > 1e-12
        return float(abs(z.sum()) * np.min(cap[big] / np.abs(z[big])))
    return free._max_roll_share(work, cap)


def _per_state(model: RoverModel, free: FreeSideSlope, C: np.ndarray, theta: np.ndarray,
               ground: np.ndarray, cg: np.ndarray, mass: np.ndarray, tr: float,
               lateral: float, N0: np.ndarray) -> dict[str, np.ndarray]:
    """The reference path: a Support and a FreeSideSlope LP per state."""
    n = len(C)
    out = {k: np.empty(n) for k in KEYS}
    for i in range(n):
        s = _support(model, ground[i].T, cg[i], float(mass[i]), tr, lateral)
        left, right = (s.tipover_angle(p)[0] for p in (1.5 * math.pi, 0.5 * math.pi))
        out["side_slope_locked"][i] = math.degrees(min(left, right))
        out["uphill"][i] = math.degrees(s.tipover_angle(math.pi)[0])
        out["downhill"][i] = math.degrees(s.tipover_angle(0.0)[0])
        out["least"][i] = math.degrees(s.least_tipover_angle()[0])
        out["side_slope"][i] = min(free.at(C[i], theta, N0[i]))
    return out


__all__ = ["rest_loads", "route_tipover", "side_slopes"]
