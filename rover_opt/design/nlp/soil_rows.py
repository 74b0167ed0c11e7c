"""A design NLP node's rows on soft soil (docs/model.md §18.4): what §18.2's controller solves
per state, written into the node so that the design and the soil are one NLP.

Each node carries, per planar wheel j, the slip s_j and the entry angle θ1_j with Wong–Reece's
vertical balance W(θ1_j, s_j) = N_j/n_j and the pull DP(θ1_j, s_j) = f_j/n_j as rows
(:func:`~rover_opt.ground.wheel_soil.wheel_soil_integrals`: explicit, so the Hessian is exact),
and with ``margin`` also the entry angles θ1⁺_j, θ1⁻_j of the same load at ±s_max (their own
balances) for the drawbar-pull margin. The motors give the soil's torque n_j·T_j, at the rate
ω_j = E_j·u + ω_roll,j·s_j/(1 − s_j); the node's lost power is Σ_j n_j·(T_j·ω_j + c·T_j²) −
u·τ·E (the copper loss and the soil's compaction and slip losses: the motors' power less the
work that changes the rover's mechanical energy, as on rigid ground).

The route-wide bounds are epigraph unknowns copied at every node (like μ): Z ≥ z_j (sinkage,
m), S ≥ |s_j| (slip) and, with ``margin``, M ≤ the margin of every wheel. Unweighted and
unbounded, Z is fixed out of reach and S at s_max, where its rows are the slip limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from rover_opt.core.expr import evaluate
from rover_opt.ground.soil import Soil
from rover_opt.ground.wheel_soil import MAX_ENTRY_ANGLE, wheel_soil_integrals
from rover_opt.rover.soil_traction import carrier_indices

if TYPE_CHECKING:
    from rover_opt.rover.dynamics import RoverModel

#: The objectives a design on soil adds: the largest sinkage (m) and |slip| over wheels and
#: nodes, and the least drawbar-pull margin (maximized; only when a study asks for it).
SOIL_OBJECTIVES = ("sinkage", "slip", "drawbar_margin")

#: Where an unused sinkage epigraph is fixed, m: beyond any wheel's sinkage (radius ≤ 5 m).
FAR_SINKAGE = 10.0

#: The entry angles stay this far inside (0, 90°): the model's contact is at most a half-wheel.
ANGLE_EPS = 1e-4


@dataclass(frozen=True)
class SoilGround:
    """The soil under a design NLP's route (one soil everywhere).

    Attributes
    ----------
    soil : Soil
    max_slip : float
        Largest |slip| at the nodes (the study's back-off applied).
    margin : bool
        Carry the drawbar-pull margin (two more entry angles per wheel and node).
    load_floor : float
        Least load of a physical wheel, N (the soil model needs one: §18.2's floor).
    """

    soil: Soil
    max_slip: float
    margin: bool = False
    load_floor: float = 0.0

    @property
    def objectives(self) -> tuple[str, ...]:
        return SOIL_OBJECTIVES if self.margin else SOIL_OBJECTIVES[:2]

    @property
    def n_bounds(self) -> int:
        """The epigraph copies per node: Z, S (and M)."""
        return len(self.objectives)


@dataclass(frozen=True)
class SoilRows:
    """What :func:`soil_rows` adds to a node: equalities and inequalities (with names), each
    wheel's motor torque n_j·T_j (N·m, planar wheel), the soil's torque T_j per physical wheel
    and the node's lost power (W)."""

    eq: list[Any]
    eq_names: list[str]
    ineq: list[Any]
    ineq_names: list[str]
    drive: Any
    torque: Any
    loss: Any


def wheel_geometry(model: RoverModel, theta: Any) -> tuple[Any, Any, Any]:
    """Rim radius, width and grouser height (m) at parameters ``theta`` (numbers or SX)."""
    R = model.rover
    env = dict(zip(R.parameters, ca.vertsplit(theta) if isinstance(theta, ca.SX)
                   else list(np.asarray(theta, float)), strict=True))
    count, height = R.grousers
    h = evaluate(height, env) if count else 0.0
    return env[R.wheel_radius], evaluate(R.wheel_width, env), h


def soil_rows(model: RoverModel, ground: SoilGround, theta: Any, tau: Any, N: Any, f: Any,
              E: Any, G: Any, u: Any, slip: Any, th1: Any, th1m: Any, bounds: Any,
              weight: float, N_min: float, equal: bool) -> SoilRows:
    """The node's soil rows (see the module) at parameters ``theta`` for planar torques
    ``tau``, loads ``N`` and pulls ``f`` (N), rigid motor-rate factors ``E``, coordinate
    rates ``G`` and speed ``u`` (m/s); ``slip``, ``th1`` (nw each), ``th1m`` (2·nw with a
    margin: θ1⁺ then θ1⁻) and ``bounds`` ([Z, S(, M)]) are the node's unknowns. Rows are in
    units of a physical wheel's share of the ``weight`` (N); ``N_min`` (N) is the least
    normal force of a planar wheel, above the soil's floor; with ``equal`` every physical
    wheel's motor gives the same torque."""
    nw = model.nw
    n = ca.DM(model.counts)
    w0 = weight / float(np.sum(model.counts))
    r0 = float(model.param(model.rover.wheel_radius))
    Rw, B, h = wheel_geometry(model, theta)
    soil, wn = ground.soil, model.rover.wheel_names
    carrier = carrier_indices(model)
    eq, eqn, ineq, inn = [], [], [], []
    T, z, W, F = [], [], N / n, f / n
    for j in range(nw):
        w_, dp_, t_ = wheel_soil_integrals(soil, th1[j], slip[j], Rw, B, h)
        eq += [(w_ - W[j]) / w0, (dp_ - F[j]) / w0]
        eqn += [f"soil load {wn[j]}", f"soil pull {wn[j]}"]
        T.append(t_)
        z.append(2 * Rw * ca.sin(th1[j] / 2) ** 2)
    T = ca.vertcat(*T)
    drive = n * T
    rel = E * u
    roll = ca.vertcat(*[rel[j] - G[carrier[j]] * u for j in range(nw)])
    omega = rel + roll * slip / (1 - slip)
    c_loss = model.rover.motors.loss_coefficient
    loss = ca.sum1(n * (T * omega + c_loss * T**2)) - u * ca.dot(E, tau)
    if equal:
        eq += [T[j] - T[0] for j in range(1, nw)]
        eqn += [f"equal torques {wn[j]}" for j in range(1, nw)]
    Z, S = bounds[0], bounds[1]
    for j in range(nw):
        ineq += [(N[j] - n[j] * ground.load_floor - N_min) / w0, S - slip[j], S + slip[j],
                 (Z - z[j]) / r0]
        inn += [f"normal force {wn[j]}", f"slip {wn[j]} (+)", f"slip {wn[j]} (-)",
                f"sinkage {wn[j]}"]
    if ground.margin:
        M = bounds[2]
        for j in range(nw):
            w_hi, dp_hi, _ = wheel_soil_integrals(soil, th1m[j], ground.max_slip, Rw, B, h)
            w_lo, dp_lo, _ = wheel_soil_integrals(soil, th1m[nw + j], -ground.max_slip, Rw,
                                                  B, h)
            eq += [(w_hi - W[j]) / w0, (w_lo - W[j]) / w0]
            eqn += [f"soil load at +s_max {wn[j]}", f"soil load at -s_max {wn[j]}"]
            ineq += [(dp_hi - F[j] - M * W[j]) / w0, (F[j] - dp_lo - M * W[j]) / w0]
            inn += [f"drawbar margin {wn[j]} (pull)", f"drawbar margin {wn[j]} (brake)"]
    return SoilRows(eq, eqn, ineq, inn, drive, T, loss)


@dataclass(frozen=True)
class SoilStart:
    """The initial design on soil at the NLP's nodes: §18.2's controller at every node.

    Attributes
    ----------
    tau, slip, th1 : ndarray (n, nw)
        The rigid model's torques (N·m), slips and entry angles (rad).
    th1m : ndarray (n, 2·nw)
        Entry angles of the same loads at +s_max, then −s_max (with a margin; else empty).
    torque : ndarray (n, nw)
        The soil's torque per physical wheel, N·m.
    sinkage, margin : ndarray (n, nw)
        Sinkage (m) and the drawbar-pull margin at ±s_max (§18.4).
    success : ndarray (n,) of bool
        The controller found forces at the node.
    """

    tau: np.ndarray
    slip: np.ndarray
    th1: np.ndarray
    th1m: np.ndarray
    torque: np.ndarray
    sinkage: np.ndarray
    margin: np.ndarray
    success: np.ndarray

    @property
    def max_sinkage(self) -> float:
        return float(self.sinkage.max())

    @property
    def max_slip(self) -> float:
        return float(np.abs(self.slip).max())

    @property
    def min_margin(self) -> float:
        return float(self.margin.min())


def soil_start(model: RoverModel, ground: SoilGround, C: np.ndarray, theta: np.ndarray,
               speed: float, mode: str, N_min: float) -> SoilStart:
    """§18.2's controller (``mode``: 'optimal' or 'equal') at the nodes' states ``C`` of the
    design ``theta`` at ``speed`` (m/s), each node started from the last; a node without
    forces keeps the controller's last iterate (the NLP starts infeasible there)."""
    from rover_opt.ground.wheel_soil import wheel_soil_function
    from rover_opt.rover.soil_traction import SoilTraction, soil_wheel

    wheel = soil_wheel(model, theta)
    st = SoilTraction(model, wheel, max_slip=ground.max_slip, N_min=N_min)
    T = model.evaluate_route(C, theta)
    nw, n = model.nw, len(C)
    soils = (ground.soil,) * nw
    out = {k: np.zeros((n, nw)) for k in ("tau", "slip", "th1", "torque", "sinkage")}
    ok = np.zeros(n, bool)
    loads = np.zeros((n, nw))
    pulls = np.zeros((n, nw))
    prev = None
    for i in range(n):
        r = st.solve(T.at(i), speed, 0.0, soils, mode, prev)
        if not r.success and prev is not None:
            r = st.solve(T.at(i), speed, 0.0, soils, mode)
        prev = r.x if r.success else None
        ok[i] = r.success
        out["tau"][i], out["slip"][i], out["th1"][i] = r.x[:nw], r.x[nw:2 * nw], r.x[2 * nw:]
        out["torque"][i], out["sinkage"][i] = r.torque / model.counts, r.sinkage
        loads[i], pulls[i] = r.N, r.f
    W = np.maximum(loads / model.counts, ground.load_floor)
    F = pulls / model.counts
    ws = wheel_soil_function(ground.soil, wheel.grouser_height).map(n * nw)
    sides = []
    for s in (ground.max_slip, -ground.max_slip):
        res = ws(W.ravel(), s, wheel.radius, wheel.width)
        sides.append((np.asarray(res[0]).reshape(n, nw), np.asarray(res[3]).reshape(n, nw)))
    (dp_hi, th_hi), (dp_lo, th_lo) = sides
    margin = np.minimum(dp_hi - F, F - dp_lo) / W
    lo, hi = entry_bounds()
    th1m = np.clip(np.nan_to_num(np.hstack([th_hi, th_lo]), nan=0.3), lo, hi)
    if not ground.margin:
        th1m = np.zeros((n, 0))
    return SoilStart(out["tau"], out["slip"], np.clip(out["th1"], lo, hi), th1m,
                     out["torque"], out["sinkage"], margin, ok)


def entry_bounds() -> tuple[float, float]:
    """The box of every entry-angle unknown, rad."""
    return ANGLE_EPS, MAX_ENTRY_ANGLE - ANGLE_EPS


__all__ = ["FAR_SINKAGE", "SOIL_OBJECTIVES", "SoilGround", "SoilRows", "SoilStart",
           "entry_bounds", "soil_rows", "soil_start", "wheel_geometry"]
