"""Re-run a design through the simulator on a fine grid and measure it (docs/model.md §8:
every optimum is verified).

Nothing here uses the NLP's unknowns: positions come from Newton assembly on every state,
torques from the traction QPs. The geometric checks are the very functions the NLP imposes
at its nodes (:mod:`rover_opt.design.checks`), evaluated on the re-run's states, so that the two
cannot disagree on what a limit means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from rover_opt.analysis.friction import FrictionSolver, exact_model, friction_profile
from rover_opt.analysis.simulate import Route, build_route, forward_dynamics
from rover_opt.core.util import Progress
from rover_opt.design.checks import VIOLATION_TOL, GeometricChecks, reference_pose
from rover_opt.design.limits import Limits
from rover_opt.design.speed import SpeedProfile, traversal_time
from rover_opt.rover.dynamics import RouteTerms, RoverModel
from rover_opt.rover.power import battery_power
from rover_opt.rover.stability_route import route_tipover
from rover_opt.rover.stress import route_stresses
from rover_opt.rover.traction import TractionController, describe

METRIC_NAMES = ("energy_J", "energy_J_per_m", "peak_torque_Nm", "cg_straightness_m",
                "min_normal_margin_N", "max_friction_use", "min_clearance_m",
                "mu_required_optimal", "mu_required_equal", "traversal_time_s",
                "battery_energy_J", "battery_energy_J_per_m", "mass_kg", "structural_margin",
                "tipover_side_slope_deg", "tipover_side_slope_locked_deg", "tipover_uphill_deg",
                "tipover_downhill_deg")


@dataclass
class Metrics:
    """A design's performance over the route, from the simulator.

    energy_J: copper loss ∫ c·Σ τ²/n dt with traction-QP torques (equal torques when the
    limits say ``torques: equal``); energy_J_per_m: energy_J over the distance the reference
    wheel centre travels along its path; peak_torque_Nm: the largest per-physical-wheel torque when
    each state uses its least-peak torques (or the equal ones); cg_straightness_m:
    RMS distance of the CG path from the chord through its ends; min_normal_margin_N:
    min_j,t (N_j − N_min); max_friction_use: max |f|/(μN); min_clearance_m: lowest clearance
    point above the ground; mu_required_optimal, mu_required_equal: the route maxima of
    μ_req at the speed, with any torques and with equal torques (:mod:`rover_opt.analysis.friction`;
    inf where no torques meet the normal-force floor and the motor limits); traversal_time_s:
    the time to cross the route, ∫ dσ/u; battery_energy_J: what the battery delivers,
    ∫ P_b dt with the battery power of docs/model.md §17.5 (mechanical power, copper loss,
    gearbox friction, regeneration at η, housekeeping P0) at the same torques, and per metre;
    mass_kg: the rover's mass (bodies, structure and wheels); structural_margin: the least
    (σ_allow − σ)/σ_allow over the structured links' sections and the states, σ_allow =
    yield / the study's safety factor (1 without one; NaN for a rover without a structure);
    tipover_side_slope_deg: the least over the states of the steepest side slope the rover
    stands on before a wheel lifts, its suspension free, with the re-run's loads;
    tipover_side_slope_locked_deg, tipover_uphill_deg, tipover_downhill_deg: the same of the
    support polygon, the suspension locked (docs/model.md §19; NaN without three_d.track).
    ``violations`` lists every limit broken between or at nodes.
    """

    energy_J: float
    energy_J_per_m: float
    peak_torque_Nm: float
    cg_straightness_m: float
    min_normal_margin_N: float
    max_friction_use: float
    min_clearance_m: float
    mu_required_optimal: float
    mu_required_equal: float
    traversal_time_s: float
    battery_energy_J: float
    battery_energy_J_per_m: float
    mass_kg: float
    structural_margin: float
    tipover_side_slope_deg: float
    tipover_side_slope_locked_deg: float
    tipover_uphill_deg: float
    tipover_downhill_deg: float
    feasible: bool
    violations: list[str] = field(default_factory=list)
    #: A speed profile's forward run (:func:`track_profile`), None at constant speed.
    tracking: dict | None = field(default=None, repr=False)
    #: On soft soil, the soil's metrics (:func:`~rover_opt.design.study.soil.apply_soil`).
    soil: dict | None = None

    def as_dict(self) -> dict[str, float]:
        """The metrics by name (the soil's too, on soil)."""
        return {**{k: getattr(self, k) for k in METRIC_NAMES}, **(self.soil or {})}


def cg_straightness(cg: np.ndarray) -> float:
    """RMS distance (m) of points (n, 2) from the straight line through the first and last."""
    L = cg[-1] - cg[0]
    rel = cg - cg[0]
    d = (rel[:, 0] * L[1] - rel[:, 1] * L[0]) / np.linalg.norm(L)
    return float(np.sqrt(np.mean(d**2)))


def evaluate_design(model: RoverModel, theta: np.ndarray, speed: float, span: tuple[float, float],
                    n_points: int, limits: Limits, *, checks: GeometricChecks | None = None,
                    c0: np.ndarray | None = None, progress: bool = False,
                    profile: SpeedProfile | None = None, route: Route | None = None,
                    friction_needed: bool = True) -> tuple[Metrics, pd.DataFrame, Route]:
    """Simulate ``theta`` at constant ``speed`` (m/s), or following a speed ``profile``, over
    ``span`` (m) with ``n_points`` states and measure it against ``limits``.

    Parameters
    ----------
    checks : GeometricChecks, optional
        The geometric checks with the reference pose (a design problem's ``checks``);
        default: built with this design's first state as the reference.
    c0 : ndarray, optional
        Warm start of the first assembly (selects the branch).
    profile : SpeedProfile, optional
        The speed along the route (a free profile's optimum; u² quadratic between its
        nodes): every state gets its u and u̇ = ½·d(u²)/dσ, the traction QPs the wanted u̇.
    route : Route, optional
        The same design already assembled over ``span`` with ``n_points`` states (another
        speed over the same states needs no second assembly).
    friction_needed : bool
        False: skip the route's μ_req (one LP sequence per state, most of the cost; the
        metrics then hold NaN). Feasibility does not depend on it.

    Returns
    -------
    Metrics, DataFrame, Route
        The metrics, a per-state table and the assembled route.
    """
    R = model.rover
    if route is None:
        route = build_route(model, theta, span=span, n_points=n_points, c0=c0,
                            progress=progress)
    xs, C, sigma = route.xs, route.C, route.sigma
    if profile is None:
        u, udot = np.full(n_points, float(speed)), np.zeros(n_points)
    else:
        u, udot = profile.at(xs, route.terms.g_s)
    times = traversal_time(sigma, u)
    if checks is None:
        checks = GeometricChecks(model, reference_pose(model, C[0], theta))
    loss = TractionController(model, mu=limits.mu, N_min=limits.N_min)
    peak = TractionController(model, mu=limits.mu, N_min=limits.N_min, objective="peak")
    n = model.counts
    ref = model.kin.position_name
    bar = Progress(n_points, "re-run (traction QPs)", enabled=progress)
    equal = limits.torques == "equal"  # no traction controller: equal torques everywhere
    # Every state's QPs in one batched call each (TractionController.solve_route).
    T = route.terms
    a = loss.equal_route(T, u, udot) if equal else loss.solve_route(T, u, udot)
    b = a if equal else peak.solve_route(T, u, udot)
    bar(n_points)
    bar.close()
    viol = [f"{ref}={xs[i]:.3f} m: {describe(a.violations[i])}"
            for i in np.flatnonzero(~a.feasible)]
    cols: dict[str, np.ndarray] = {"x_ref": xs, "t": times, "u": u, "udot": udot,
                                   "power": a.power, "peak_phys": np.abs(b.tau / n).max(axis=1)}
    for j, w in enumerate(R.wheel_names):
        cols.update({f"tau_{w}": a.tau[:, j], f"N_{w}": a.N[:, j], f"f_{w}": a.f[:, j],
                     f"use_{w}": a.friction_use[:, j]})
    df = pd.DataFrame(cols)
    cg = np.asarray(model.cg.map(n_points)(c=C.T, theta=theta)["cg"]).T
    df["cg_x"], df["cg_y"] = cg[:, 0], cg[:, 1]
    _, measure = checks.evaluate(C, theta, limits)
    for col, values in checks.series(measure).items():
        df[col] = values
    viol += checks.violations(xs, measure, limits, ref)
    extent = checks.envelope_extent(C, theta)
    df["envelope_length"] = extent[0]
    viol += checks.envelope_violations(xs, extent, limits, ref)
    clear = [measure[:, i] for i, rw in enumerate(checks.rows) if rw.kind == "clearance"]
    Nmat = df[[f"N_{w}" for w in R.wheel_names]].to_numpy()
    use = df[[f"use_{w}" for w in R.wheel_names]].to_numpy()
    mu_opt, mu_eq = (route_mu_required(model, theta, speed, span, n_points, C, limits.N_min,
                                       None if profile is None else (u, udot), route.terms)
                     if friction_needed else (math.nan, math.nan))
    mass = float(model.cg(c=C[0], theta=theta)["mass"])
    if limits.max_mass is not None and mass > limits.max_mass * (1 + 1e-9):
        viol.append(f"mass {mass:.4g} kg > {limits.max_mass:.4g} kg")
    energy = float(np.trapezoid(df["power"], df["t"]))
    # The wheels' rates relative to their carriers, ω_j = E_j·u (E: eq. 54's torque rates).
    df["battery_power"] = battery_power(R, a.tau, np.asarray(T.E) * u[:, None],
                                        np.asarray(n, float))
    battery = float(np.trapezoid(df["battery_power"], df["t"]))
    length = float(sigma[-1] - sigma[0])
    margin = math.nan
    if R.structure is not None:
        margin, worst, df["structural_margin"] = _structure(model, theta, C, T, u, a.tau,
                                                            limits)
        if limits.safety_factor is not None and margin < -VIOLATION_TOL:
            i, where = worst
            viol.append(f"{ref}={xs[i]:.3f} m: stress at {where} exceeds yield / "
                        f"{limits.safety_factor:g} (margin {margin:.3g})")
    tip = route_tipover(model, C, theta, N0=a.N)
    locked = float(np.min(tip["side_slope_locked"]))
    lim_side = limits.side_slope_locked_deg
    if lim_side is not None and locked < lim_side - 1e-6 \
            and not any(" side slope (locked) " in v for v in viol):
        i = int(np.argmin(tip["side_slope_locked"]))
        viol.append(f"{ref}={xs[i]:.3f} m: side slope (locked) {locked:.2f} deg < "
                    f"{lim_side:g} deg (about an edge the reference pose's support polygon "
                    "did not have)")
    free_min = float(np.min(tip["side_slope"]))
    if limits.side_slope_deg is not None and free_min < limits.side_slope_deg - 1e-6:
        i = int(np.argmin(tip["side_slope"]))
        viol.append(f"{ref}={xs[i]:.3f} m: side slope {free_min:.2f} deg < "
                    f"{limits.side_slope_deg:g} deg (the suspension free: a wheel of a pair "
                    "lifts)")
    m = Metrics(
        energy_J=energy, energy_J_per_m=energy / length,
        peak_torque_Nm=float(df["peak_phys"].max()),
        cg_straightness_m=cg_straightness(cg),
        min_normal_margin_N=float((Nmat - limits.N_min).min()),
        max_friction_use=float(np.nanmax(np.abs(use))),
        min_clearance_m=float(min(c.min() for c in clear)) if clear else math.nan,
        mu_required_optimal=mu_opt, mu_required_equal=mu_eq,
        traversal_time_s=float(times[-1]), battery_energy_J=battery,
        battery_energy_J_per_m=battery / length,
        mass_kg=mass, structural_margin=margin,
        tipover_side_slope_deg=free_min,
        tipover_side_slope_locked_deg=locked, tipover_uphill_deg=float(np.min(tip["uphill"])),
        tipover_downhill_deg=float(np.min(tip["downhill"])), feasible=not viol,
        violations=viol)
    return m, df, route


def _structure(model: RoverModel, theta: np.ndarray, C: np.ndarray, T: RouteTerms,
               u: np.ndarray, tau: np.ndarray, limits: Limits
               ) -> tuple[float, tuple[int, str], np.ndarray]:
    """The structural margin of every state with the re-run's QP torques and their ground
    forces and u̇ (docs/model.md §17.4): the least, where (state, section), and per state."""
    worst = [r.worst for r in route_stresses(model, C, theta, T, u, tau,
                                             limits.safety_factor or 1.0)]
    per = np.array([math.nan if w is None else w.margin for w in worst])
    if np.all(np.isnan(per)):
        return math.nan, (0, ""), per
    k = int(np.nanargmin(per))
    return float(per[k]), (k, f"{worst[k].link} {worst[k].end}"), per


#: Bound of the forward run's speed error for a profile to count as followed, m/s.
TRACKING_TOL = 0.01
#: The tracking run's RK4 step, s: the 1-DOF motion and the PI loop are slow beside it (the
#: shipped study's largest speed error is 1.28 mm/s at 20 ms, 1.34 mm/s at 10 ms and 2 ms).
FORWARD_DT = 2e-2


def track_profile(model: RoverModel, theta: np.ndarray, profile: SpeedProfile,
                  series: pd.DataFrame, c0: np.ndarray | None = None,
                  progress: bool = False) -> dict:
    """A forward run (RK4 of eq. 54, :func:`~rover_opt.analysis.simulate.forward_dynamics`)
    in which the rover's own speed loop (the description's PI, equal torques) tracks
    ``profile``, with the re-run's QP torques (``series``: its per-state table) fed forward,
    from the re-run's first pose ``c0`` (its branch).

    Returns
    -------
    dict
        reached_end, max_speed_error_m_s, rms_speed_error_m_s, tolerance_m_s,
        within_tolerance (max error ≤ :data:`TRACKING_TOL` and the end reached), time_s, the
        slip and lift-off intervals (events: t0, t1, wheel, kind; the forward model rolls
        without slip and only flags them) and its series (a DataFrame).
    """
    xs = series["x_ref"].to_numpy()
    taus = series[[f"tau_{w}" for w in model.rover.wheel_names]].to_numpy()
    T = float(series["t"].iloc[-1])
    fw = forward_dynamics(model, theta, speed=lambda x: float(profile.at(x, 1.0)[0]),
                          span=(xs[0], xs[-1]), u0=float(series["u"].iloc[0]),
                          t_max=2 * T + 5.0, dt=FORWARD_DT, progress=progress, c0=c0,
                          feedforward=lambda x: np.array([np.interp(x, xs, taus[:, j])
                                                          for j in range(taus.shape[1])]))
    err = np.abs((fw.data["u"] - fw.data["u_ref"]).to_numpy())
    return {"reached_end": fw.reached_end, "max_speed_error_m_s": float(err.max()),
            "rms_speed_error_m_s": float(np.sqrt(np.mean(err**2))),
            "tolerance_m_s": TRACKING_TOL,
            "within_tolerance": bool(fw.reached_end and err.max() <= TRACKING_TOL),
            "time_s": float(fw.data["t"].iloc[-1]),
            "events": [{"t0": a, "t1": b, "wheel": w, "kind": k} for a, b, w, k in fw.events[:20]],
            "series": fw.data}


def route_mu_required(model: RoverModel, theta: np.ndarray, speed: float,
                      span: tuple[float, float], n_points: int, C: np.ndarray,
                      N_min: float, motion: tuple[np.ndarray, np.ndarray] | None = None,
                      terms: RouteTerms | None = None) -> tuple[float, float]:
    """Route maxima of μ_req (optimal, equal torques) at ``speed``: on the re-run's states
    ``C`` at a speed or where the path has no kinks; quasi-statically on a path with kinks,
    on the exact path with its one-sided kink states. ``motion``: (u, u̇) per state instead
    of the constant speed (a speed profile); ``terms``: the states' terms if at hand."""
    if motion is not None or speed > 0 or exact_model(model) is model:
        T = model.evaluate_route(C, theta) if terms is None else terms
        u, udot = motion if motion is not None else (np.full(len(C), speed), np.zeros(len(C)))
        opt, eq, _, _ = FrictionSolver(model, N_min).route(T, u, udot)
        return float(opt.max()), float(eq.max())
    prof = friction_profile(model, theta, speed, route=span, n_points=n_points, c0=C[0],
                            N_min=N_min)
    return prof.worst("optimal")[0], prof.worst("equal")[0]


__all__ = ["METRIC_NAMES", "Metrics", "cg_straightness", "evaluate_design", "route_mu_required",
           "track_profile"]
