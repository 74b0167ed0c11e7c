"""The paper's two simulations (§V) and the speed-limit study.

- :func:`inverse_dynamics`: constant speed of wheel 2 across the route; QP torques and
  equal torques side by side (paper §V.1, Fig. 8a).
- :func:`forward_dynamics`: equal torques from a PI speed controller, integrated with RK4;
  slip and lift-off intervals marked (paper §V.2, Fig. 8b). ``controller='coast'`` integrates
  τ = 0, the energy-conservation check.
- :func:`speed_limit`: the highest constant speed at which equal or QP torques keep every
  wheel in contact and within friction; where none does, the least μ that would.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rover_opt.analysis.causes import stretches
from rover_opt.core.runs import RunOwner, staged_folder
from rover_opt.core.util import Progress
from rover_opt.rover.dynamics import GRAVITY, RouteTerms, RoverModel, Terms
from rover_opt.rover.traction import TractionController, Violation, describe


@dataclass
class Route:
    """An assembled route: reference abscissas, coordinates, terms, arc length and time."""

    xs: np.ndarray
    C: np.ndarray
    terms: RouteTerms
    sigma: np.ndarray

    def state(self, i: int) -> Terms:
        """The terms of state ``i``."""
        return self.terms.at(i)


def build_route(model: RoverModel, theta: np.ndarray | None = None, step: float = 1e-3,
                span: tuple[float, float] | None = None, progress: bool = False,
                n_points: int | None = None, c0: np.ndarray | None = None) -> Route:
    """Assemble the rover along its route and evaluate every term there (``map``).

    Parameters
    ----------
    step : float
        Spacing of the reference wheel's contact abscissa, m (unless ``n_points`` is given).
    span : (float, float), optional
        Start and end of that abscissa, m; default :meth:`Kinematics.route`.
    n_points : int, optional
        Number of states instead of a step.
    c0 : ndarray, optional
        Warm start of the first assembly (selects the branch of a new design).
    """
    th = model.theta0 if theta is None else theta
    lo, hi = span if span is not None else model.kin.route(th)
    n = n_points if n_points is not None else int(round((hi - lo) / step)) + 1
    xs = np.linspace(lo, hi, n)
    bar = Progress(len(xs), "assembling", enabled=progress)
    C = model.kin.march(xs, th, c0, progress=bar)
    bar.close()
    T = model.evaluate_route(C, th)
    rho = 1 / T.g_s
    sigma = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(xs))])
    return Route(xs, C, T, sigma)


def _coord_columns(model: RoverModel, C: np.ndarray, th: np.ndarray) -> dict[str, np.ndarray]:
    R = model.rover
    cols = {f"x_{w}": C[:, j] for j, w in enumerate(R.wheel_names)}
    cols.update({a: C[:, model.nw + i] for i, a in enumerate(R.angles)})
    cg = np.asarray(model.cg.map(len(C))(c=C.T, theta=th)["cg"])
    cols["cg_x"], cols["cg_y"] = cg[0], cg[1]
    return cols


@dataclass
class InverseResult:
    """Series of an inverse-dynamics run (one row per route node) and what failed where."""

    data: pd.DataFrame
    route: Route
    speed: float
    infeasible_qp: list[str] = field(default_factory=list)
    infeasible_equal: list[str] = field(default_factory=list)
    #: Every infeasible stretch of the route, per mode (:func:`.causes.stretches`).
    stretches_qp: list[dict] = field(default_factory=list)
    stretches_equal: list[dict] = field(default_factory=list)

    @property
    def success(self) -> bool:
        """True when QP torques were feasible along the whole route."""
        return bool(self.data["feasible_qp"].all())


def inverse_dynamics(model: RoverModel, theta: np.ndarray | None = None, speed: float | None = None,
                     step: float = 1e-3, route: Route | None = None, progress: bool = False,
                     controller: TractionController | None = None) -> InverseResult:
    """Constant speed ``u`` at the reference wheel over the route (paper §V.1).

    Returns
    -------
    InverseResult
        ``data`` columns: t (s), sigma (m), x_<wheel> (m), the angles (rad), cg_x, cg_y (m);
        for ``qp`` and ``eq`` torques: tau_*_<wheel> (N·m), N_*, f_* (N), use_* (f/μN),
        feasible_*, power_* (W), violations_*; and the terms M_udot, N_u2, gW, kK (N).
    """
    th = model.theta0 if theta is None else theta
    u = model.rover.drive.speed if speed is None else speed
    rt = route if route is not None else build_route(model, th, step, progress=progress)
    tc = controller if controller is not None else TractionController(model)
    n = len(rt.xs)
    names = model.rover.wheel_names
    out: dict[str, Any] = {"t": rt.sigma / u, "sigma": rt.sigma, "x_ref": rt.xs}
    out.update(_coord_columns(model, rt.C, th))
    T = rt.terms
    out["M_udot"] = np.zeros(n)
    out["N_u2"] = T.N * u**2
    out["gW"] = GRAVITY * T.W
    out["kK"] = T.kK
    bar = Progress(n, "traction QP", enabled=progress)
    # All states' QPs in one batched call (TractionController.solve_route).
    rec = {"qp": tc.solve_route(T, u), "eq": tc.equal_route(T, u)}
    bar(n)
    bar.close()
    bad: dict[str, list[str]] = {"qp": [], "eq": []}
    runs: dict[str, list[dict]] = {"qp": [], "eq": []}
    for tag, r in rec.items():
        for j, w in enumerate(names):
            out[f"tau_{tag}_{w}"] = r.tau[:, j].copy()
            out[f"N_{tag}_{w}"] = r.N[:, j].copy()
            out[f"f_{tag}_{w}"] = r.f[:, j].copy()
            out[f"use_{tag}_{w}"] = r.friction_use[:, j].copy()
        out[f"feasible_{tag}"] = r.feasible.copy()
        out[f"power_{tag}"] = r.power.copy()
        out[f"violations_{tag}"] = [describe(v) for v in r.violations]
        bad[tag] = [f"{model.kin.position_name}={rt.xs[i]:.3f} m: {describe(r.violations[i])}"
                    for i in np.flatnonzero(~r.feasible)]
        # Every infeasible stretch, with what is broken there (a state the controller could
        # not serve without naming a limit still counts).
        per = [() if ok else (v or (Violation("all", "infeasible", math.nan),))
               for ok, v in zip(r.feasible, r.violations, strict=True)]
        runs[tag] = [st.as_dict() for st in stretches(rt.xs, per)]
    return InverseResult(pd.DataFrame(out), rt, u, bad["qp"], bad["eq"], runs["qp"],
                         runs["eq"])


@dataclass
class ForwardResult:
    """Series of a forward run and the slip / lift-off intervals (t0, t1, wheel, kind)."""

    data: pd.DataFrame
    events: list[tuple[float, float, str, str]]
    stopped_early: bool
    reached_end: bool

    @property
    def success(self) -> bool:
        return self.reached_end and not self.events


def forward_dynamics(model: RoverModel, theta: np.ndarray | None = None,
                     speed: float | Callable[[float], float] | None = None, dt: float = 2e-3,
                     t_max: float = 60.0, controller: str = "pi", u0: float = 0.0,
                     span: tuple[float, float] | None = None, stop_at_first: bool = False,
                     progress: bool = False,
                     feedforward: Callable[[float], np.ndarray] | None = None,
                     c0: np.ndarray | None = None) -> ForwardResult:
    """Integrate eq. 54 with RK4 over the route (paper §V.2).

    Parameters
    ----------
    speed : float or callable, optional
        Reference speed of the PI controller, m/s (default: the drive speed), or a function
        of the reference abscissa (m) giving it along the route (a speed profile); the series
        then has ``u_ref``.
    feedforward : callable, optional
        Planar wheel torques (N·m) as a function of the reference abscissa, added to the PI's
        equal torques (e.g. the torques a profile was planned with).
    c0 : ndarray, optional
        Warm start of the first assembly (selects the branch, e.g. a re-run's first pose).
    dt : float
        Time step, s.
    controller : {'pi', 'coast'}
        'pi': equal torques τ_j = n_j·s with s = kp·e + ki·∫e, clipped to the motor limits;
        'coast': τ = 0 (energy is then conserved).
    u0 : float
        Initial speed, m/s.
    stop_at_first : bool
        Stop at the first slip or lift-off (where the no-slip model stops being valid).
    """
    th = model.theta0 if theta is None else theta
    R = model.rover
    if callable(speed):
        v_ref = speed
    else:
        v_const = R.drive.speed if speed is None else float(speed)

        def v_ref(s: float) -> float:
            return v_const
    lo, hi = span if span is not None else model.kin.route(th)
    kin, ref, nw = model.kin, model.kin.ref, model.nw
    n_phys = model.counts
    tc = TractionController(model)
    cache = {"c": kin.assemble(lo, th, c0)}

    def state_at(s: float) -> tuple[np.ndarray, Terms]:
        c = cache["c"]
        G = kin.rates(c, th)
        c = kin.assemble(s, th, c + G / G[ref] * (s - c[ref]))
        cache["c"] = c
        return c, model.evaluate(c, th)

    def torque(t: Terms, x: float, u: float, z: float) -> np.ndarray:
        if controller == "coast":
            return np.zeros(nw)
        s = R.drive.kp * (v_ref(x) - u) + R.drive.ki * z
        lim = tc.torque_limits(t, u)
        if feedforward is None:
            cap = float(np.min(lim / n_phys))
            return n_phys * float(np.clip(s, -cap, cap))
        return np.clip(feedforward(x) + n_phys * s, -lim, lim)

    def rhs(y: np.ndarray) -> tuple[np.ndarray, Terms, np.ndarray]:
        _, t = state_at(y[0])
        tau = torque(t, y[0], y[1], y[2])
        return np.array([t.g_s * y[1], t.udot(y[1], tau), v_ref(y[0]) - y[1]]), t, tau

    y = np.array([lo, u0, 0.0])
    rows, events, open_ev = [], [], {}
    n_steps = int(t_max / dt)
    bar = Progress(n_steps, "forward", enabled=progress)
    stopped, reached, time = False, False, 0.0
    for k in range(n_steps + 1):
        k1, t, tau = rhs(y)
        c = cache["c"].copy()
        res = tc.assess(t, y[1], tau)
        kin_energy = 0.5 * t.M * y[1] ** 2
        pot = model.potential(c=c, theta=th)
        Vg, Vs = float(pot["V_gravity"]), float(pot["V_spring"])
        row = {"t": time, "u": y[1], "u_ref": v_ref(y[0]), "x_ref": y[0], "kinetic": kin_energy,
               "V_gravity": Vg,
               "V_spring": Vs, "power": tc.power(tau)}
        row.update({n: c[j] for j, n in enumerate(model.rover.coordinate_names)})
        for j, w in enumerate(R.wheel_names):
            row.update({f"tau_{w}": tau[j], f"N_{w}": res.N[j], f"f_{w}": res.f[j],
                        f"use_{w}": res.friction_use[j]})
        kinds = {(v.wheel, v.kind) for v in res.violations if v.kind != "motor"}
        for w in R.wheel_names:
            row[f"event_{w}"] = ",".join(sorted(kd for ww, kd in kinds if ww == w))
        rows.append(row)
        for key in list(open_ev):
            if key not in kinds:
                events.append((open_ev.pop(key), time, key[0], key[1]))
        for key in kinds:
            open_ev.setdefault(key, time)
        if kinds and stop_at_first:
            stopped = True
            break
        if y[0] >= hi:
            reached = True
            break
        if y[0] < lo - 1.0 or k == n_steps:
            break
        k2, _, _ = rhs(y + 0.5 * dt * k1)
        k3, _, _ = rhs(y + 0.5 * dt * k2)
        k4, _, _ = rhs(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        time += dt
        bar(k)
    bar.close()
    for key, t0 in open_ev.items():
        events.append((t0, time, key[0], key[1]))
    events.sort()
    return ForwardResult(pd.DataFrame(rows), events, stopped, reached)


@dataclass(frozen=True)
class SpeedLimit:
    """Result of :func:`speed_limit` (speeds in m/s; None where no tested speed works)."""

    equal_speed: float | None
    qp_speed: float | None
    top_speed: float
    equal_first_failure: str
    qp_first_failure: str
    equal_mu_needed: float | None
    qp_mu_needed: float | None


#: States per batched QP call in the speed-limit study: most failing speeds fail early on the
#: route, so chunks keep the per-state loop's early exit.
ROUTE_CHUNK = 512


def _route_ok(tc: TractionController, rt: Route, u: float, mode: str) -> tuple[bool, str]:
    if mode == "equal":
        r = tc.equal_route(rt.terms, u)
    else:
        r = tc.solve_route(rt.terms, u, chunk=ROUTE_CHUNK, stop_at_infeasible=True)
    bad = np.flatnonzero(~r.feasible)
    if len(bad):
        i = int(bad[0])
        return False, f"{tc.model.kin.position_name}={rt.xs[i]:.3f} m: " \
            f"{describe(r.violations[i])}"
    return True, ""


def _highest(tc: TractionController, rt: Route, mode: str, v_lo: float, v_hi: float,
             tol: float) -> tuple[float | None, str]:
    """Highest speed on [v_lo, v_hi] below which the route works (scan, then bisect)."""
    ok, why = _route_ok(tc, rt, v_lo, mode)
    if not ok:
        return None, f"at {v_lo:.3f} m/s, {why}"
    grid = np.linspace(v_lo, v_hi, 11)
    good, fail_msg = v_lo, ""
    for v in grid[1:]:
        ok, why = _route_ok(tc, rt, v, mode)
        if not ok:
            a, b, fail_msg = good, v, f"at {v:.3f} m/s, {why}"
            while b - a > tol:
                mid = 0.5 * (a + b)
                ok, why = _route_ok(tc, rt, mid, mode)
                if ok:
                    a = mid
                else:
                    b, fail_msg = mid, f"at {mid:.3f} m/s, {why}"
            return a, fail_msg
        good = v
    return good, ""


def _mu_needed(model: RoverModel, rt: Route, u: float, mode: str) -> float | None:
    """Least friction coefficient that makes the route work at speed ``u`` (bisection)."""
    def ok(mu: float) -> bool:
        return _route_ok(TractionController(model, mu=mu), rt, u, mode)[0]
    hi = 4.0
    if not ok(hi):
        return None
    lo = 0.0
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def speed_limit(model: RoverModel, theta: np.ndarray | None = None, step: float = 5e-3,
                v_min: float = 0.01, tol: float = 2e-3, progress: bool = False) -> SpeedLimit:
    """Highest constant speed over the route with equal torques and with QP torques.

    Speeds are searched on [v_min, top speed]. Where even ``v_min`` fails, the least friction
    coefficient that would make it work at ``v_min`` is reported instead (None: no μ ≤ 4 does,
    e.g. because a wheel lifts off or the motors are too weak).
    """
    th = model.theta0 if theta is None else theta
    rt = build_route(model, th, step, progress=progress)
    tc = TractionController(model)
    top = model.rover.drive.top_speed
    v_eq, why_eq = _highest(tc, rt, "equal", v_min, top, tol)
    v_qp, why_qp = _highest(tc, rt, "qp", v_min, top, tol)
    mu_eq = _mu_needed(model, rt, v_min, "equal") if v_eq is None else None
    mu_qp = _mu_needed(model, rt, v_min, "qp") if v_qp is None else None
    return SpeedLimit(v_eq, v_qp, top, why_eq, why_qp, mu_eq, mu_qp)


@dataclass
class SimulationRun:
    """What :func:`run_simulation` wrote: its summary, the run folder and whether the run
    succeeded (inverse: QP torques feasible everywhere; forward: the route's end reached)."""

    summary: dict
    folder: Path
    success: bool


def run_simulation(model: RoverModel, mode: str = "inverse", out: str | Path | None = None,
                   force: bool = False, speed: float | None = None, step: float = 1e-3,
                   dt: float = 2e-3, stop_at_first: bool = False,
                   progress: bool = True) -> SimulationRun:
    """Run the paper's inverse or forward simulation and write a run folder: series.csv,
    summary.json, fig8.png (the paper's Fig. 8 layout) and rover.png.

    Parameters
    ----------
    mode : {'inverse', 'forward'}
    out : str or Path, optional
        Default ``runs/simulate-<rover>-<mode>``; an existing folder is refused unless
        ``force``.
    speed : float, optional
        m/s (default: the drive speed).
    step : float
        Inverse: spacing of the reference abscissa, m.
    dt : float
        Forward: time step, s.
    """
    # plots load matplotlib: only when a figure is drawn
    from rover_opt.plots.report import fig8, rover_snapshots

    R, th = model.rover, model.theta0
    final = Path(out) if out else Path("runs") / f"simulate-{R.name}-{mode}"
    with staged_folder(final, RunOwner("simulate", R.name), force) as tmp:
        if mode == "inverse":
            res = inverse_dynamics(model, th, speed=speed, step=step, progress=progress)
            data, C, ok = res.data, res.route.C, res.success
            summary = {"mode": "inverse", "speed": res.speed, "nodes": len(data),
                       "qp_feasible_everywhere": res.success,
                       "equal_feasible_everywhere": bool(data["feasible_eq"].all()),
                       "qp_infeasible_states": len(res.infeasible_qp),
                       "equal_infeasible_states": len(res.infeasible_equal),
                       "qp_infeasible": res.stretches_qp,
                       "equal_infeasible": res.stretches_equal,
                       "energy_qp_J": float(np.trapezoid(data["power_qp"], data["t"])),
                       "energy_equal_J": float(np.trapezoid(data["power_eq"], data["t"]))}
            fig8(data, model, tmp / "fig8.png",
                 f"{R.name}: inverse dynamics at {res.speed} m/s (solid QP, dashed equal)")
        elif mode == "forward":
            fres = forward_dynamics(model, th, speed=speed, dt=dt, stop_at_first=stop_at_first,
                                    progress=progress)
            data, ok = fres.data, fres.reached_end
            C = data[R.coordinate_names].to_numpy()
            summary = {"mode": "forward", "reached_end": fres.reached_end,
                       "stopped_at_first_event": fres.stopped_early,
                       "events": [{"t0": a, "t1": b, "wheel": w, "kind": k}
                                  for a, b, w, k in fres.events]}
            fig8(data, model, tmp / "fig8.png", f"{R.name}: forward dynamics, equal torques "
                 "(PI); shaded: slip (red), lift-off (orange)", tags=("",), events=fres.events)
        else:
            raise ValueError(f"mode must be 'inverse' or 'forward', got {mode!r}")
        cg = np.asarray(model.cg.map(len(C))(c=C.T, theta=th)["cg"]).T
        rover_snapshots(model, C, th, tmp / "rover.png", f"{R.name} on {model.terrain.name}",
                        cg=cg)
        data.to_csv(tmp / "series.csv", index=False)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return SimulationRun(summary, final, ok)
