"""Re-run a design through the simulator on a fine grid and measure it (issue: every optimum
is verified). Nothing here uses the NLP: positions come from Newton assembly, torques from the
traction QPs, so the metrics are an independent check of what the optimizer claims."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .dynamics import RoverModel
from .optimize import Limits
from .simulate import Route, build_route
from .traction import TractionController, describe

METRIC_NAMES = ("energy_J", "peak_torque_Nm", "cg_straightness_m", "min_normal_margin_N",
                "max_friction_use", "min_clearance_m")


@dataclass
class Metrics:
    """A design's performance over the route, from the simulator.

    energy_J: copper loss ∫ c·Σ τ²/n dt with traction-QP torques; peak_torque_Nm: the largest
    per-physical-wheel torque when each state uses its least-peak torques; cg_straightness_m:
    RMS distance of the CG path from the chord through its ends; min_normal_margin_N:
    min_j,t (N_j − N_min); max_friction_use: max |f|/(μN); min_clearance_m: lowest clearance
    point above the ground. ``violations`` lists every limit broken between or at nodes.
    """

    energy_J: float
    peak_torque_Nm: float
    cg_straightness_m: float
    min_normal_margin_N: float
    max_friction_use: float
    min_clearance_m: float
    feasible: bool
    violations: list[str] = field(default_factory=list)


def cg_straightness(cg: np.ndarray) -> float:
    """RMS distance (m) of points (n, 2) from the straight line through the first and last."""
    L = cg[-1] - cg[0]
    rel = cg - cg[0]
    d = (rel[:, 0] * L[1] - rel[:, 1] * L[0]) / np.linalg.norm(L)
    return float(np.sqrt(np.mean(d**2)))


def evaluate_design(model: RoverModel, theta: np.ndarray, speed: float, span: tuple[float, float],
                    n_points: int, limits: Limits, c0: np.ndarray | None = None
                    ) -> tuple[Metrics, pd.DataFrame, Route]:
    """Simulate ``theta`` at constant ``speed`` over ``span`` with ``n_points`` states.

    Returns the metrics, a per-state table and the assembled route.
    """
    R = model.rover
    route = build_route(model, theta, span=span, n_points=n_points, c0=c0)
    xs, C, sigma = route.xs, route.C, route.sigma
    loss = TractionController(model, mu=limits.mu, N_min=limits.N_min)
    peak = TractionController(model, mu=limits.mu, N_min=limits.N_min, objective="peak")
    n = model.counts
    rows, viol = [], []
    for i in range(n_points):
        t = route.state(i)
        a = loss.solve(t, speed)
        b = peak.solve(t, speed)
        if not a.feasible:
            viol.append(f"x2={xs[i]:.3f} m: {describe(a.violations)}")
        row = {"x_ref": xs[i], "t": sigma[i] / speed, "power": a.power,
               "peak_phys": float(np.abs(b.tau / n).max())}
        for j, w in enumerate(R.wheel_names):
            row.update({f"tau_{w}": a.tau[j], f"N_{w}": a.N[j], f"f_{w}": a.f[j],
                        f"use_{w}": a.friction_use[j]})
        rows.append(row)
    df = pd.DataFrame(rows)
    P = np.asarray(model.kin.points_fun.map(n_points)(C.T, theta))
    names = model.kin.point_names
    npt = len(names)

    def pt(name: str) -> np.ndarray:
        return P[:, names.index(name)::npt].T  # (n, 2)

    cg = np.asarray(model.cg.map(n_points)(C.T, theta)[0]).T
    df["cg_x"], df["cg_y"] = cg[:, 0], cg[:, 1]
    ground = model.terrain.profile_function()
    clear = []
    for p in R.checks.clearance_points:
        xy = pt(p)
        gap = xy[:, 1] - np.asarray(ground(xy[:, 0])[0]).ravel()
        df[f"clearance_{p}"] = gap
        clear.append(gap)
        if limits.clearance is not None and gap.min() < limits.clearance - 1e-6:
            k = int(np.argmin(gap))
            viol.append(f"x2={xs[k]:.3f} m: clearance {p} {gap.min():.4f} m "
                        f"< {limits.clearance} m")
    r = model.param(R.wheel_radius, theta)
    if limits.wheel_gap is not None:
        cen = {w.name: pt(w.centre) for w in R.wheels}
        for a_, b_ in R.checks.same_track:
            dist = np.linalg.norm(cen[a_] - cen[b_], axis=1)
            if dist.min() < 2 * r + limits.wheel_gap - 1e-6:
                viol.append(f"wheels {a_} and {b_} come within {dist.min() - 2 * r:.4f} m")
    if limits.transmission_deg is not None:
        for a_, j_, b_ in R.checks.transmission:
            u1, u2 = pt(a_) - pt(j_), pt(b_) - pt(j_)
            cr = (u1[:, 0] * u2[:, 1] - u1[:, 1] * u2[:, 0]) / (
                np.linalg.norm(u1, axis=1) * np.linalg.norm(u2, axis=1))
            ang = np.degrees(np.arcsin(np.clip(np.abs(cr), 0, 1)))
            df[f"transmission_{j_}_deg"] = ang
            if ang.min() < limits.transmission_deg - 1e-4 or np.any(np.sign(cr) != np.sign(cr[0])):
                viol.append(f"transmission angle at {j_} down to {ang.min():.1f} deg")
    for sp in R.springs:
        L = np.linalg.norm(pt(sp.b) - pt(sp.a), axis=1)
        df[f"spring_{sp.name}_length"] = L
        if limits.spring_min is not None and L.min() < limits.spring_min - 1e-6:
            viol.append(f"spring {sp.name} shorter than {limits.spring_min} m ({L.min():.4f})")
        if limits.spring_max is not None and L.max() > limits.spring_max + 1e-6:
            viol.append(f"spring {sp.name} longer than {limits.spring_max} m ({L.max():.4f})")
    if limits.max_length is not None:
        length = pt(R.wheels[-1].centre)[:, 0] - pt(R.wheels[0].centre)[:, 0] + 2 * r
        if length.max() > limits.max_length + 1e-6:
            viol.append(f"length {length.max():.3f} m > {limits.max_length} m")
    if limits.max_height is not None:
        hmax = max(float((pt(p)[:, 1] - np.asarray(ground(pt(p)[:, 0])[0]).ravel()).max())
                   for ln in R.links for p in ln)
        if hmax > limits.max_height + 1e-6:
            viol.append(f"height {hmax:.3f} m > {limits.max_height} m")
    Nmat = df[[f"N_{w}" for w in R.wheel_names]].to_numpy()
    use = df[[f"use_{w}" for w in R.wheel_names]].to_numpy()
    m = Metrics(
        energy_J=float(np.trapezoid(df["power"], df["t"])),
        peak_torque_Nm=float(df["peak_phys"].max()),
        cg_straightness_m=cg_straightness(cg),
        min_normal_margin_N=float((Nmat - limits.N_min).min()),
        max_friction_use=float(np.nanmax(np.abs(use))),
        min_clearance_m=float(min(c.min() for c in clear)) if clear else math.nan,
        feasible=not viol, violations=viol)
    return m, df, route


__all__ = ["METRIC_NAMES", "Metrics", "cg_straightness", "evaluate_design"]
