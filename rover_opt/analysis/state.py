"""One state of a rover on its route, as ``rover-opt inspect`` reports it: the pose, the terms
of eq. 54, the ground-force maps and the traction controller's torques."""

from __future__ import annotations

from typing import Any

import numpy as np

from rover_opt.analysis.friction import FrictionSolver
from rover_opt.core.errors import AssemblyError
from rover_opt.core.util import Progress, json_number
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.joints import PinsUndefined, joint_forces
from rover_opt.rover.stress import stress_solver
from rover_opt.rover.structure import structure_mass
from rover_opt.rover.traction import TractionController

MARCH_STEP = 2e-3  # m: the assembly walks from the route start to stay on the reference branch


class OutsideRoute(ValueError):
    """The asked reference abscissa is not within the route."""


def assemble_on_route(model: RoverModel, x_ref: float, theta: np.ndarray | None = None,
                      progress: bool = False) -> np.ndarray:
    """The coordinates at reference abscissa ``x_ref`` (m) on the reference branch, reached by
    marching from the start of the route in steps of at most 2 mm.

    Raises
    ------
    OutsideRoute
        ``x_ref`` is not within the route.
    AssemblyError
        The linkage cannot be assembled on the way; the message gives where and names the
        asked position.
    """
    th = model.theta0 if theta is None else theta
    lo, hi = model.kin.route(th)
    if not lo <= x_ref <= hi:
        raise OutsideRoute(f"{x_ref:g} m is outside the route [{lo:.3f}, {hi:.3f}] m of the "
                           f"reference wheel {model.rover.reference_wheel}")
    n = max(2, int(np.ceil(abs(x_ref - lo) / MARCH_STEP)) + 1)
    xs = np.linspace(lo, x_ref, n)
    bar = Progress(n, "assembling", enabled=progress and n > 5000)
    try:
        return model.kin.march(xs, th, progress=bar)[-1]
    except AssemblyError as e:
        where = f"; on the way from the route start {lo:.4f} m to the asked {x_ref:.4f} m" \
            if e.x_ref != x_ref else ""
        raise AssemblyError(e.loop, e.x_ref, e.detail + where, source=e.source,
                            ref_name=e.ref_name) from None
    finally:
        bar.close()


def _lists(a: Any) -> Any:
    return np.asarray(a, dtype=float).tolist()


def inspect_state(model: RoverModel, x_ref: float, u: float | None = None,
                  progress: bool = False) -> dict:
    """Everything about one state, as plain data (JSON/YAML-ready).

    Parameters
    ----------
    x_ref : float
        The reference wheel's contact abscissa, m (within the route).
    u : float, optional
        Speed, m/s (default: the drive speed).

    Returns
    -------
    dict
        rover, terrain, reference_wheel, x_ref (m), u (m/s); x (contact abscissas, m) and
        angles (rad); M, N, W, K, kK, E (eq. 54; K is None unless there is one spring);
        contact: N_x, N_tau, f_x, f_tau (N = N_x + N_tau·τ at this u); wheels: each wheel's
        normal and friction force (N) and friction use f/(μ·N) (signed) at the QP's and at equal
        torques; mu_required: μ_req here (optimal and equal torques, u̇ = 0, inf where no
        torques meet the limits) and the torques that reach it; traction: the QP's and
        the equal torques (N·m), their feasibility and violations; joints: the force at every
        pin at the QP's torques, ``{pin: {"x": F_x, "y": F_y}}`` in N, world frame, exerted by
        the frame nearer the root body on the other (:mod:`rover_opt.rover.joints`); None,
        with ``joints_undefined`` saying why, when the description leaves them open;
        structure (a rover with a ``structure:`` block): the rover's and the structure's mass
        (kg), each link's, and the least margin to yield over the links' sections at the QP's
        torques with the worst section (:mod:`rover_opt.rover.stress`).
    """
    R, th = model.rover, model.theta0
    u = R.drive.speed if u is None else u
    c = assemble_on_route(model, x_ref, th, progress)
    t = model.evaluate(c, th)
    tc = TractionController(model)
    qp, eq = tc.solve(t, u), tc.equal(t, u)
    # μ_req here at this speed (u̇ = 0), the least friction any torques need: the QP's torques
    # above keep friction use within μ with the least loss, not the least friction.
    need = FrictionSolver(model).at(t, u)
    k = model.spring_stiffness(th)
    # The pins at the QP's torques, with the u̇ they give (the wanted 0 when eq. 54 is met).
    udot = t.udot(u, qp.tau)
    try:
        jf = joint_forces(model, c, th, u, udot, qp.tau, qp.N, qp.f)
        joints: dict | None = jf.as_dict()
        why = None
    except PinsUndefined as e:  # a valid rover whose pins its description leaves open
        joints, why = None, str(e)
    structure = None
    if R.structure is not None and joints is not None:
        sm = structure_mass(R, th)
        res = stress_solver(model).evaluate(c, th, u, udot, qp.tau, jf)
        w = res.worst
        structure = {"mass_kg": float(model.cg(c=c, theta=th)["mass"]),
                     "structure_mass_kg": float(sm.total),
                     "links_kg": {ln.name: float(ln.mass) for ln in sm.links},
                     "least_margin_to_yield": None if w is None else w.margin,
                     "worst_section": None if w is None else
                     {"link": w.link, "at": w.end, "stress_MPa": w.stress / 1e6,
                      "axial_N": w.axial, "moment_Nm": w.moment}}
    return {
        "rover": R.name, "terrain": model.terrain.name, "reference_wheel": R.reference_wheel,
        "x_ref": x_ref, "u": u, "x": _lists(c[: model.nw]),
        "angles": {a: float(c[model.nw + i]) for i, a in enumerate(R.angles)},
        "M": t.M, "N": t.N, "W": t.W,
        "K": t.kK / float(k[0]) if len(k) == 1 else None, "kK": t.kK,
        "E": _lists(t.E),
        "contact": {"N_x": _lists(t.Nx0 + t.Nx2 * u**2), "N_tau": _lists(np.atleast_2d(t.Ntau)),
                    "f_x": _lists(t.fx0 + t.fx2 * u**2), "f_tau": _lists(np.atleast_2d(t.ftau))},
        "wheels": {w: {"N_qp": float(qp.N[j]), "f_qp": float(qp.f[j]),
                       "friction_use_qp": float(qp.friction_use[j]),
                       "N_equal": float(eq.N[j]), "f_equal": float(eq.f[j]),
                       "friction_use_equal": float(eq.friction_use[j])}
                   for j, w in enumerate(R.wheel_names)},
        "mu_required": {"optimal": json_number(need.optimal), "equal": json_number(need.equal),
                        # None where no torques meet the limits (not the LP's last iterate)
                        "tau_optimal": _lists(need.tau_optimal)
                        if np.isfinite(need.optimal) else None},
        "traction": {"feasible": qp.feasible, "tau_qp": _lists(qp.tau),
                     "tau_equal": _lists(eq.tau), "equal_feasible": eq.feasible,
                     "violations_qp": [v.__dict__ for v in qp.violations],
                     "violations_equal": [v.__dict__ for v in eq.violations]},
        "joints": joints,
        **({} if why is None else {"joints_undefined": why}),
        **({} if structure is None else {"structure": structure}),
    }
