"""Traction on soft soil (docs/model.md §18.2): what each wheel's soil asks of its motor when
the rover's dynamics set the wheel's load and pull.

The rigid model's ground forces at a state are affine in the torques τ that set them: N_j =
N0_j + Ntau_j·τ, f_j = f0_j + ftau_j·τ, with eq. 54, E·τ = M·u̇ + N·u² + g·W + kK. On soil a
physical wheel of planar wheel j carries W_j = N_j/n_j and must develop the drawbar pull
F_j = f_j/n_j; its slip s_j follows from DP(W_j, s_j) = F_j (Wong–Reece,
:mod:`rover_opt.ground.wheel_soil`), its motor gives the soil's torque T(W_j, s_j), not
f_j·r, and turns, relative to its carrier, at

    ω_j = E_j·u + ω_roll,j·s_j/(1 − s_j),   ω_roll,j = E_j·u − ω_carrier,j,

the rigid rate plus the extra spin of a wheel that slips (ω_roll is the wheel's own rolling
rate v/r; slip s = 1 − v/(ω·r)). The drive's power is Σ_j n_j·(T_j·ω_j + c·T_j²), the
mechanical power (now with the soil's compaction and slip losses) and the copper loss.

Two controllers, each one small NLP per state (Ipopt, built once per set of soils under the
wheels): ``optimal`` chooses the forces (through τ) that minimize that power with every wheel
at a slip within ±``max_slip``, its load above the floor and below what sinks it to the axle,
and its motor within its limit; ``equal`` gives every physical wheel the same motor torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.errors import ConfigError
from rover_opt.core.expr import value
from rover_opt.core.util import quiet_stdout
from rover_opt.ground.soil import Soil
from rover_opt.ground.wheel_soil import (
    MAX_ENTRY_ANGLE,
    vertical_load_function,
    wheel_soil_function,
    wheel_soil_integrals,
)
from rover_opt.rover.dynamics import GRAVITY, RoverModel, Terms
from rover_opt.rover.traction import motor_limits

MODES = ("optimal", "equal")
#: What the optimal controller may choose the forces for (:class:`SoilTraction`).
AIMS = ("power", "sinkage", "slip", "margin")


#: Least load on a wheel in soil as a share of the rover's weight per physical wheel: the soil
#: model needs a load (log W); a wheel barely touching carries this much.
LOAD_FLOOR_SHARE = 1e-3

#: The rim widths soil is computed for, m: narrower is a typo of units, wider no wheel.
MIN_WIDTH, MAX_WIDTH = 1e-3, 5.0

#: Slips (from 0 to max_slip) at which a wheel's most pull is sampled for its margin.
MARGIN_SLIPS = 7

#: The entry-angle unknown of a wheel on rigid ground (pinned there; no soil to sink into).
RIGID_ANGLE = 0.1


@dataclass(frozen=True)
class SoilWheel:
    """The wheel as the soil sees it: rim radius and width (m), grouser height (m, 0 none)."""

    radius: float
    width: float
    grouser_height: float = 0.0


@dataclass(frozen=True)
class SoilTractionResult:
    """One state on soil, one controller.

    Attributes
    ----------
    success : bool
        Ipopt found forces meeting every limit.
    status : str
        Ipopt's return status.
    tau : ndarray (nw,)
        The rigid model's torques that set the ground forces, N·m (planar wheels).
    torque : ndarray (nw,)
        What each planar wheel's motors give, n_j·T_j, N·m.
    N, f : ndarray (nw,)
        Load and pull of each planar wheel, N.
    slip, sinkage : ndarray (nw,)
        Of each wheel (dimensionless; m).
    margin : ndarray (nw,)
        Drawbar-pull margin: (max DP(W_j, s) − F_j)/W_j over slips s in [0, s_max] when
        pulling, (F_j − min DP(W_j, s))/W_j over [−s_max, 0] when braking (sampled, the
        wheel's own slip included); ≥ 0 wherever the wheel develops its pull.
    power : float
        The drive's electrical power Σ n_j·(T_j·ω_j + c·T_j²), W.
    x : ndarray
        The NLP's solution ``[tau, slip, theta1]`` (a start for the next state).
    """

    success: bool
    status: str
    tau: np.ndarray
    torque: np.ndarray
    N: np.ndarray
    f: np.ndarray
    slip: np.ndarray
    sinkage: np.ndarray
    margin: np.ndarray
    power: float
    x: np.ndarray


def carrier_indices(model: RoverModel) -> list[int]:
    """The coordinate of each wheel's carrier angle (the wheel's rate relative to its motor
    less the carrier's rate is its own rolling rate, which slip spins up)."""
    R = model.rover
    return [model.nw + list(R.angles).index(w.carrier) for w in R.wheels]


def soil_wheel(model: RoverModel, theta: np.ndarray | None = None) -> SoilWheel:
    """The description's wheel as the soil sees it, at parameters ``theta``.

    Raises
    ------
    ConfigError
        ``wheel.width`` missing (soil needs it), or a grouser taller than the radius.
    """
    R = model.rover
    th = model.theta0 if theta is None else np.asarray(theta, dtype=float)
    if R.wheel_width is None:
        raise ConfigError(R.source, "wheel.width", "soft soil needs the rim's width: add "
                          "wheel.width (m, a number or an expression of parameters)")
    env = dict(zip(R.parameters, (float(v) for v in th), strict=True))
    r = value(R.wheel_radius, env)
    b = value(R.wheel_width, env)
    if not MIN_WIDTH <= b <= MAX_WIDTH:
        raise ConfigError(R.source, "wheel.width", f"must be in [{MIN_WIDTH:g}, {MAX_WIDTH:g}] m "
                          f"(a rim), got {b:g}")
    count, height = R.grousers
    h = value(height, env) if count else 0.0
    if not 0 <= h <= r:
        raise ConfigError(R.source, "wheel.grousers.height", f"must be in [0, {r:g}] m (the "
                          f"radius), got {h:g}")
    return SoilWheel(r, b, h)


class SoilTraction:
    """The two controllers on soil for one model and wheel (see the module).

    Parameters
    ----------
    model : RoverModel
    wheel : SoilWheel
    max_slip : float, optional
        Largest |slip| a wheel may run at, in (0, 0.9] (default: the description's
        ``ground.max_slip``, else :data:`~rover_opt.rover.description.DEFAULT_MAX_SLIP`).
    N_min : float, optional
        Least normal force, N (default: the description's, raised to the soil's floor).
    aim : {'power', 'sinkage', 'slip', 'margin'}
        What the optimal controller chooses the forces for: the least drive power (the
        default), or the least largest sinkage or |slip| or the most drawbar-pull margin at
        ±``max_slip`` (each with the power as a tie-break): the controller a design for that
        objective assumes (docs/model.md §18.4).
    sinkage_cap : float, optional
        Largest sinkage of every wheel, m (a bound: an ε-constraint of a sweep).
    margin_floor : float, optional
        Least drawbar-pull margin at ±``max_slip`` of every wheel on soil (a bound).
    """

    def __init__(self, model: RoverModel, wheel: SoilWheel, max_slip: float | None = None,
                 N_min: float | None = None, aim: str = "power",
                 sinkage_cap: float | None = None, margin_floor: float | None = None):
        if aim not in AIMS:
            raise ValueError(f"aim must be one of {AIMS}, got {aim!r}")
        self.aim, self.sinkage_cap, self.margin_floor = aim, sinkage_cap, margin_floor
        if max_slip is None:
            max_slip = model.rover.ground.max_slip
        if not 0 < max_slip <= 0.9:
            raise ValueError(f"max_slip must be in (0, 0.9], got {max_slip!r}")
        self.model, self.wheel, self.max_slip = model, wheel, float(max_slip)
        R = model.rover
        self.n = np.asarray(model.counts, dtype=float)
        self.c_loss = R.motors.loss_coefficient
        mass = float(model.cg(c=np.zeros(model.nc), theta=model.theta0)["mass"])
        self.N_min = max(R.ground.N_min if N_min is None else float(N_min), 0.0)
        self.W_floor = LOAD_FLOOR_SHARE * GRAVITY * mass / float(self.n.sum())
        self.carrier = carrier_indices(model)
        self.weight = GRAVITY * mass
        self._solvers: dict[tuple, dict[str, Any]] = {}

    # ---- one state -------------------------------------------------------------------------
    def rates(self, t: Terms, u: float) -> tuple[np.ndarray, np.ndarray]:
        """The rigid motor rates E_j·u and the wheels' rolling rates v_j/r, rad/s."""
        rel = np.asarray(t.E, dtype=float) * u
        G = np.asarray(t.G, dtype=float)
        return rel, rel - G[self.carrier] * u

    def solve(self, t: Terms, u: float, udot: float, soils: tuple[Soil | None, ...],
              mode: str = "optimal", x0: np.ndarray | None = None) -> SoilTractionResult:
        """The forces, slips and motor torques of one controller at one state.

        Parameters
        ----------
        t : Terms
            Eq. 54's terms at the state.
        u, udot : float
            Speed (m/s) and acceleration (m/s²).
        soils : tuple of Soil or None
            The soil under each wheel (None: rigid ground, Coulomb friction with the
            description's μ).
        mode : {'optimal', 'equal'}
        x0 : ndarray, optional
            A start ``[tau, slip, theta1]`` (e.g. the previous state's ``x``).
        """
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        nw = self.model.nw
        soils = tuple(soils)
        S = self._solver(soils, mode)
        rel, roll = self.rates(t, u)
        lim = motor_limits(self.model.counts, self.model.rover.motors, t, u)
        N0 = np.asarray(t.Nx0 + t.Nx2 * u**2, dtype=float)
        f0 = np.asarray(t.fx0 + t.fx2 * u**2, dtype=float)
        Nt, ft = np.atleast_2d(t.Ntau), np.atleast_2d(t.ftau)
        b = t.required_drive(u, udot)
        p = np.concatenate([N0, Nt.ravel(), f0, ft.ravel(), np.asarray(t.E, float), [b], rel,
                            roll, lim])
        if x0 is None or len(x0) != S["n_x"]:
            x0 = self._extend(x0[:3 * nw] if x0 is not None and len(x0) >= 3 * nw
                              else self._start(t, b, N0, Nt, f0, ft, soils), S["n_x"])
        sol = S["solver"](x0=x0, p=p, lbx=S["lbx"], ubx=S["ubx"], lbg=S["lbg"], ubg=S["ubg"])
        status = S["solver"].stats()["return_status"]
        x = np.asarray(sol["x"]).ravel()
        out = S["values"](x, p)
        tau, slip = x[:nw], x[nw:2 * nw]
        N, f, torque, z, margin, power = (np.asarray(v).ravel() for v in out)
        ok = status == "Solve_Succeeded"
        return SoilTractionResult(ok, status, tau, torque, N, f, slip, z, margin,
                                  float(power[0]), x)

    def _extend(self, x3: np.ndarray, n_x: int) -> np.ndarray:
        """A start [τ, s, θ1] with the aim's unknowns: the epigraph at the start's own slip or
        sinkage, the entry angles at ±s_max at the start's, the margin at −1."""
        nw = self.model.nw
        x = list(x3)
        extra = n_x - 3 * nw
        if extra in (1, 2 * nw + 2):  # an epigraph of slip or sinkage
            s, th = x3[nw:2 * nw], x3[2 * nw:]
            z = 2 * np.sin(th / 2) ** 2  # sinkage over the radius
            x.append(float(np.abs(s).max() if self.aim == "slip" else z.max()) + 1e-6)
        if extra >= 2 * nw + 1:
            x += list(x3[2 * nw:]) * 2 + [-1.0]
        return np.asarray(x, float)

    def diagnose(self, t: Terms, u: float, soils: tuple[Soil | None, ...], N: np.ndarray,
                 f: np.ndarray) -> str:
        """Why a state has no forces on soil, judged at the rigid ground's least-loss loads
        ``N`` and pulls ``f`` (N, planar wheels): a motor beyond its no-load speed, a wheel
        that sinks to its axle, one that needs more pull than its soil gives within the slip
        limit, or else the wheels together."""
        R, B, h = self.wheel.radius, self.wheel.width, self.wheel.grouser_height
        names = self.model.rover.wheel_names
        lim = motor_limits(self.model.counts, self.model.rover.motors, t, u)
        for j, w in enumerate(names):
            if lim[j] <= 0:
                return (f"the motors of {w} give no torque at {u:g} m/s (beyond their no-load "
                        "speed)")
        slips = np.linspace(-self.max_slip, self.max_slip, 2 * MARGIN_SLIPS - 1)
        for j, w in enumerate(names):
            sl = soils[j]
            if sl is None:
                continue
            W, F = max(N[j] / self.n[j], self.W_floor), f[j] / self.n[j]
            axle = float(vertical_load_function(sl, h)(MAX_ENTRY_ANGLE, 0.0, R, B))
            if W >= axle:
                return (f"{w} sinks to its axle: a wheel carries at most {axle:.3g} N in "
                        f"{sl.name or 'this soil'}, it has {W:.3g} N")
            ws = wheel_soil_function(sl, h).map(len(slips))
            dp = np.asarray(ws(np.full(len(slips), W), slips, R, B)[0]).ravel()
            if not dp.min() <= F <= dp.max():
                return (f"{w} needs a pull of {F / W:.3g} of its load; within slip "
                        f"±{self.max_slip:g} {sl.name or 'this soil'} gives it "
                        f"{dp.min() / W:.3g} to {dp.max() / W:.3g}")
        return ("no split of the forces meets every wheel's slip, load and motor limits at "
                "once")

    def _start(self, t: Terms, b: float, N0: np.ndarray, Nt: np.ndarray, f0: np.ndarray,
               ft: np.ndarray, soils: tuple[Soil | None, ...]) -> np.ndarray:
        """The least-norm τ of eq. 54, a small slip in the direction of each wheel's pull,
        and Bekker's static entry angle for each wheel's load."""
        E = np.asarray(t.E, dtype=float)
        tau = E * b / max(float(E @ E), 1e-12)
        f = f0 + ft @ tau
        N = np.maximum(N0 + Nt @ tau, self.n * self.W_floor)
        slip = np.clip(0.5 * f / N, -0.5 * self.max_slip, 0.5 * self.max_slip)
        R = self.wheel.radius
        th = np.array([float(wheel_soil_function(sl, self.wheel.grouser_height)(
            W=Nj / nj, s=0.0, R=R, b=self.wheel.width)["theta1"])
            if sl is not None and math.isfinite(Nj) else RIGID_ANGLE
            for sl, Nj, nj in zip(soils, N, self.n, strict=True)])
        slip[[sl is None for sl in soils]] = 0.0
        th = np.clip(np.nan_to_num(th, nan=0.3), 1e-3, MAX_ENTRY_ANGLE - 1e-3)
        return np.concatenate([tau, slip, th])

    # ---- the NLP, built once per soils and mode ----------------------------------------------
    def _solver(self, soils: tuple[Soil | None, ...], mode: str) -> dict[str, Any]:
        """Unknowns x = [τ (nw), s (nw), θ1 (nw)]: each wheel's entry angle is an unknown
        with its vertical balance a row, so the NLP is explicit (SX, exact Hessian) and the
        axle bound θ1 < 90° a plain bound; the margins (which need the balance solved at
        ±s_max) are evaluated after the solve."""
        key = (soils, mode)
        if key in self._solvers:
            return self._solvers[key]
        nw, n = self.model.nw, self.n
        R, B, h = self.wheel.radius, self.wheel.width, self.wheel.grouser_height
        x = ca.SX.sym("x", 3 * nw)
        tau, s, th1 = x[:nw], x[nw:2 * nw], x[2 * nw:]
        p = ca.SX.sym("p", 6 * nw + 2 * nw * nw + 1)
        k = 0

        def take(m: int) -> ca.SX:
            nonlocal k
            out = p[k:k + m]
            k += m
            return out

        N0, Nt = take(nw), ca.reshape(take(nw * nw), nw, nw).T
        f0, ft = take(nw), ca.reshape(take(nw * nw), nw, nw).T
        E, b, rel, roll, lim = take(nw), take(1), take(nw), take(nw), take(nw)
        N = N0 + ca.mtimes(Nt, tau)
        f = f0 + ca.mtimes(ft, tau)
        nd = ca.DM(n)
        W, F = N / nd, f / nd
        w0 = self.weight / float(n.sum())  # rows in units of a wheel's share of the weight
        mu = self.model.rover.ground.mu
        Wm, DP, T, z, rigid = [], [], [], [], []
        for j in range(nw):
            if soils[j] is None:
                # A wheel on rigid ground: Coulomb friction, no slip, the rigid torque; its
                # balance and pull rows pin θ1 and s instead.
                Wm.append(W[j] + (th1[j] - RIGID_ANGLE) * w0)
                DP.append(F[j] + s[j] * w0)
                T.append(tau[j] / n[j])
                z.append(ca.SX(0))
                rigid += [mu * N[j] - f[j], mu * N[j] + f[j]]
                continue
            w_, dp_, t_ = wheel_soil_integrals(soils[j], th1[j], s[j], R, B, h)
            Wm.append(w_)
            DP.append(dp_)
            T.append(t_)
            z.append(2 * R * ca.sin(th1[j] / 2) ** 2)
        Wm, DP, T, z = ca.vertcat(*Wm), ca.vertcat(*DP), ca.vertcat(*T), ca.vertcat(*z)
        omega = rel + roll * s / (1 - s)
        torque = nd * T
        power = ca.sum1(nd * (T * omega + self.c_loss * T**2))
        g = [(ca.dot(E, tau) - b) / self.weight, (Wm - W) / w0, (DP - F) / w0,
             (N - nd * self.W_floor - self.N_min) / self.weight, lim - torque, lim + torque,
             ca.vertcat(*rigid) / self.weight]
        lbg = [0.0] * (1 + 2 * nw) + [0.0] * (3 * nw + len(rigid))
        ubg = [0.0] * (1 + 2 * nw) + [math.inf] * (3 * nw + len(rigid))
        if mode == "equal":
            g.append(T[1:] - T[0])
            lbg += [0.0] * (nw - 1)
            ubg += [0.0] * (nw - 1)
        # Power in units of the weight at 1 m/s: an objective of order one.
        objective = power / self.weight
        aim = self.aim if mode == "optimal" else "power"
        xs_extra, lbx_extra, ubx_extra = [], [], []
        soft = [j for j in range(nw) if soils[j] is not None]
        if aim in ("slip", "sinkage"):  # the epigraph of the largest |s| or z/R
            ep = ca.SX.sym("epi")
            xs_extra.append(ep)
            lbx_extra.append(0.0)
            ubx_extra.append(10.0)
            if aim == "slip":
                rows = [ep - s[j] for j in soft] + [ep + s[j] for j in soft]
            else:
                rows = [ep - z[j] / R for j in soft]
            g.append(ca.vertcat(*rows))
            lbg += [0.0] * len(rows)
            ubg += [math.inf] * len(rows)
            objective = ep + 1e-3 * objective
        if self.sinkage_cap is not None and soft:
            g.append(ca.vertcat(*[self.sinkage_cap / R - z[j] / R for j in soft]))
            lbg += [0.0] * len(soft)
            ubg += [math.inf] * len(soft)
        if aim == "margin" or self.margin_floor is not None:
            # The margin at ±s_max (as the design NLP has it, §18.4): each soil wheel's entry
            # angles at the slip limit carrying its load, and M with DP+ − F ≥ M·W and
            # F − DP− ≥ M·W.
            thp, thm, M = ca.SX.sym("thp", nw), ca.SX.sym("thm", nw), ca.SX.sym("M")
            xs_extra += [thp, thm, M]
            rows_eq, rows_in = [], []
            for j in range(nw):
                if soils[j] is None:  # pinned: a rigid wheel has no slip limit's pull
                    rows_eq += [thp[j] - RIGID_ANGLE, thm[j] - RIGID_ANGLE]
                    continue
                wp, dpp, _ = wheel_soil_integrals(soils[j], thp[j], self.max_slip, R, B, h)
                wm, dpm, _ = wheel_soil_integrals(soils[j], thm[j], -self.max_slip, R, B, h)
                rows_eq += [(wp - W[j]) / w0, (wm - W[j]) / w0]
                rows_in += [(dpp - F[j] - M * W[j]) / w0, (F[j] - dpm - M * W[j]) / w0]
            g += [ca.vertcat(*rows_eq), ca.vertcat(*rows_in)]
            lbg += [0.0] * (len(rows_eq) + len(rows_in))
            ubg += [0.0] * len(rows_eq) + [math.inf] * len(rows_in)
            lbx_extra += [1e-4] * (2 * nw) + [-10.0 if self.margin_floor is None
                                              else float(self.margin_floor)]
            ubx_extra += [MAX_ENTRY_ANGLE - 1e-4] * (2 * nw) + [10.0]
            if aim == "margin":
                objective = -M + 1e-3 * objective
        x_all = ca.vertcat(x, *xs_extra) if xs_extra else x
        nlp = {"x": x_all, "p": p, "f": objective, "g": ca.vertcat(*g)}
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": 1e-9, "ipopt.max_iter": 100}
        with quiet_stdout():
            solver = ca.nlpsol(f"soil_traction_{mode}", "ipopt", nlp, opts)
        # The margins: the most pull (and braking) each wheel's load develops at any slip
        # within ±s_max, sampled with the wheel's own slip among the samples (DP need not
        # grow with slip: a soft sand's peaks below the limit), the balance solved inside.
        n_x = x_all.shape[0]
        xm, pm = ca.MX.sym("x", n_x), ca.MX.sym("p", p.shape[0])
        grid = np.linspace(0.0, self.max_slip, MARGIN_SLIPS)[1:]
        vals = ca.Function("v", [x_all, p], [N, f, torque, z, power])
        Nv, fv, tq, zv, pw = vals(xm, pm)
        margin = []
        for j in range(nw):
            if soils[j] is None:  # rigid: the friction coefficient left unused
                margin.append(mu - ca.fabs(fv[j]) / ca.fmax(Nv[j], n[j] * self.W_floor))
                continue
            ws = wheel_soil_function(soils[j], h)
            Wj = ca.fmax(Nv[j] / n[j], self.W_floor)
            sj = xm[nw + j]
            own = ws(W=Wj, s=sj, R=R, b=B)["DP"]
            hi = ca.mmax(ca.vertcat(own, *[ws(W=Wj, s=g, R=R, b=B)["DP"] for g in grid]))
            lo = ca.mmin(ca.vertcat(own, *[ws(W=Wj, s=-g, R=R, b=B)["DP"] for g in grid]))
            Fj = fv[j] / n[j]
            margin.append(ca.fmin(hi - Fj, Fj - lo) / Wj)
        big = 1e3 * float(np.max(n)) * self.model.rover.motors.stall_torque
        eps = 1e-4
        entry = {"solver": solver,
                 "values": ca.Function("values", [xm, pm],
                                       [Nv, fv, tq, zv, ca.vertcat(*margin), pw]),
                 "lbx": np.r_[np.full(nw, -big), np.full(nw, -self.max_slip),
                              np.full(nw, eps), lbx_extra],
                 "ubx": np.r_[np.full(nw, big), np.full(nw, self.max_slip),
                              np.full(nw, MAX_ENTRY_ANGLE - eps), ubx_extra],
                 "lbg": np.array(lbg), "ubg": np.array(ubg), "n_x": n_x}
        self._solvers[key] = entry
        return entry


__all__ = ["AIMS", "MODES", "SoilTraction", "SoilTractionResult", "SoilWheel", "carrier_indices",
           "soil_wheel"]
