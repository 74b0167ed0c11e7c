"""μ_req, the friction a rover needs (docs/model.md §11.3), at one state and along a route.

μ_req at a state (Thüer et al., J. Field Robotics 2007) is the least friction coefficient at
which wheel torques exist that satisfy the equation of motion (eq. 54) with N_j ≥ N_min and the
motor limits (eq. 68):

- ``optimal``: any torques, what a traction controller can reach. min over τ of
  max_j |f_j(τ)|/N_j(τ) on the polytope {E·τ = b, N(τ) ≥ N_min, |τ_j| ≤ τ_max,j}: a generalized
  linear-fractional program, solved by the Dinkelbach-type method of Crouzeix, Ferland and
  Schaible (1985): each step an LP, λ decreasing to μ_req (superlinearly).
- ``equal``: τ_j = n_j·s (no controller); s follows from eq. 54, so μ_req is explicit.

Where no torques meet the floor and the motor limits, μ_req is infinite (no friction helps).

Quasi-static (u = 0, u̇ = 0) unless a speed is given. Quasi-static metrics on the envelope
path use the exact path, and at every kink the one-contact limit on each side is evaluated as
its own state, so the route maximum is exact rather than sampled (the states of a crossing:
:mod:`rover_opt.analysis.crossing`). At a speed the smoothed path is used (at a sharp corner
the exact path would be an impact). The highest step a rover climbs with a given μ is in
:mod:`rover_opt.analysis.climb`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.analysis.causes import (
    Binding,
    Stretch,
    route_causes,
    skipped_kink_warning,
    stretches,
)
from rover_opt.analysis.crossing import (
    SkippedKink,
    march_through_dead_points,
    reparameterized,
    with_kink_states,
)
from rover_opt.analysis.friction_batch import (
    _LP_TOL,
    START_RATIO,
    finite_and_driven,
    phase1_lps,
    route_needs,
    step_lps,
)
from rover_opt.core.compiled import kernels_on
from rover_opt.core.errors import AssemblyError, SolverError
from rover_opt.core.util import quiet_stdout, raise_if_interrupted
from rover_opt.ground.path import EnvelopePath
from rover_opt.rover.dynamics import RouteTerms, RoverModel, Terms
from rover_opt.rover.traction import motor_limits

MODES = ("optimal", "equal")
log = logging.getLogger("rover_opt")


@dataclass(frozen=True)
class FrictionNeed:
    """μ_req at one state for both torque modes (inf: no torques meet the normal-force floor
    and the motor limits) and the torques that reach it, N·m."""

    optimal: float
    equal: float
    tau_optimal: np.ndarray
    tau_equal: np.ndarray


class FrictionSolver:
    """μ_req at states of one model; the LPs are built once.

    Parameters
    ----------
    model : RoverModel
    N_min : float, optional
        Least normal force, N (default: the description's).
    """

    #: False: :meth:`route` goes state by state even on the kernel path (benchmarks compare
    #: the two in one process; ``use_kernels(False)`` selects it too).
    batched = True

    def __init__(self, model: RoverModel, N_min: float | None = None):
        R = model.rover
        self.N_min = R.ground.N_min if N_min is None else float(N_min)
        self.n, self.motors = model.counts, R.motors
        nw = model.nw
        self.nw = nw
        with quiet_stdout():
            # Phase 1: least violation of eq. 54 and of the normal-force floor.
            self.lp1 = ca.conic("mu_phase1", "qpoases",
                                {"a": ca.Sparsity.dense(1 + nw, 2 * nw + 2)},
                                {"printLevel": "none", "error_on_fail": False})
            # Dinkelbach step: min z s.t. (±f_j − λ·N_j) ≤ z·d_j, floor, eq. 54.
            self.lp2 = ca.conic("mu_step", "qpoases", {"a": ca.Sparsity.dense(1 + 3 * nw, nw + 1)},
                                {"printLevel": "none", "error_on_fail": False})

    def _fallback(self, kind: str, **args: Any) -> dict:
        """The same LP by HiGHS's simplex (qpOASES's homotopy can stall on a degenerate or
        badly scaled LP)."""
        shape = {"phase1": (1 + self.nw, 2 * self.nw + 2),
                 "step": (1 + 3 * self.nw, self.nw + 1)}[kind]
        cache = self.__dict__.setdefault("_highs", {})
        if kind not in cache:
            with quiet_stdout():
                cache[kind] = ca.conic(f"mu_{kind}_highs", "highs",
                                       {"a": ca.Sparsity.dense(*shape)},
                                       {"highs": {"output_flag": False}, "error_on_fail": False})
        with quiet_stdout():
            sol = cache[kind](**args)
        if not cache[kind].stats()["success"]:
            raise SolverError(f"μ_req LP ({kind}) failed in qpOASES and HiGHS: "
                              f"{cache[kind].stats()['return_status']}")
        return sol

    def solve_lp(self, kind: str, args: dict) -> np.ndarray:
        """x of one LP (``kind`` 'phase1' or 'step') by qpOASES, or by HiGHS where it fails."""
        lp = self.lp1 if kind == "phase1" else self.lp2
        sol = lp(**args)
        raise_if_interrupted()  # CasADi turns a Ctrl-C inside the solver into a failure
        if not lp.stats()["success"]:
            sol = self._fallback(kind, **args)
        return np.asarray(sol["x"]).ravel()

    def route(self, T: RouteTerms, u: float | np.ndarray = 0.0, udot: float | np.ndarray = 0.0
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`at` at every state of ``T`` (speeds ``u``, accelerations ``udot``: scalars or
        one per state): (μ_req optimal, equal, their torques). The LPs of all states are
        batched (:mod:`rover_opt.analysis.friction_batch`); under ``use_kernels(False)`` this
        is the per-state loop."""
        n = len(T)
        u = np.broadcast_to(np.asarray(u, dtype=float), (n,))
        udot = np.broadcast_to(np.asarray(udot, dtype=float), (n,))
        if kernels_on() and self.batched:
            return route_needs(self, T, u, udot)
        opt, eq = np.empty(n), np.empty(n)
        to, te = np.empty((n, self.nw)), np.empty((n, self.nw))
        for i in range(n):
            raise_if_interrupted()
            need = self.at(T.at(i), float(u[i]), float(udot[i]))
            opt[i], eq[i], to[i], te[i] = need.optimal, need.equal, need.tau_optimal, need.tau_equal
        return opt, eq, to, te

    def at(self, t: Terms, u: float = 0.0, udot: float = 0.0) -> FrictionNeed:
        """μ_req at a state with terms ``t`` moving at ``u`` (m/s) with acceleration ``udot``."""
        lim = motor_limits(self.n, self.motors, t, u)
        b = t.required_drive(u, udot)
        N0 = t.Nx0 + t.Nx2 * u**2
        f0 = t.fx0 + t.fx2 * u**2
        Nt, ft = np.atleast_2d(t.Ntau), np.atleast_2d(t.ftau)
        mu_eq, tau_eq = self._equal(t, b, lim, N0, f0, Nt, ft)
        with quiet_stdout():  # qpOASES prints its errors even at printLevel none
            mu_opt, tau_opt = self._optimal(t, b, lim, N0, f0, Nt, ft, mu_eq, tau_eq)
        if mu_eq < mu_opt:  # equal torques are among all torques: the LP missed a digit
            mu_opt, tau_opt = mu_eq, tau_eq
        return FrictionNeed(mu_opt, mu_eq, tau_opt, tau_eq)

    def _ratio(self, tau: np.ndarray, N0: np.ndarray, f0: np.ndarray, Nt: np.ndarray,
               ft: np.ndarray, tol: float = 0.0) -> tuple[float, np.ndarray]:
        """max_j |f_j|/N_j at ``tau`` (inf below the floor by more than ``tol``, N, or where a
        wheel without load would need friction)."""
        N = N0 + Nt @ tau
        f = f0 + ft @ tau
        if np.any(N < self.N_min - tol) or np.any((N <= 0) & (np.abs(f) > tol)):
            return math.inf, N
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(N > 0, np.abs(f) / np.where(N > 0, N, 1.0), 0.0)
        return float(r.max()), N

    def _equal(self, t: Terms, b: float, lim: np.ndarray, N0: np.ndarray, f0: np.ndarray,
               Nt: np.ndarray, ft: np.ndarray) -> tuple[float, np.ndarray]:
        den = float(np.dot(self.n, t.E))
        tau = self.n * (b / den) if den != 0 else np.full(self.nw, np.nan)
        if not np.all(np.isfinite(tau)) or np.any(np.abs(tau) > lim * (1 + 1e-12)):
            return math.inf, tau
        return self._ratio(tau, N0, f0, Nt, ft)[0], tau

    def _phase1(self, t: Terms, b: float, lim: np.ndarray, N0: np.ndarray, Nt: np.ndarray
                ) -> tuple[np.ndarray, float]:
        """Torques meeting eq. 54 and the floor, and the least violation of them (N)."""
        nw = self.nw
        lp = phase1_lps(self.N_min, np.array([b]), lim[None], t.E[None], N0[None], Nt[None])
        x = self.solve_lp("phase1", {k: v[0] for k, v in lp.items()})
        return x[:nw], abs(x[nw] - x[nw + 1]) + float(np.sum(x[nw + 2:]))

    def _optimal(self, t: Terms, b: float, lim: np.ndarray, N0: np.ndarray, f0: np.ndarray,
                 Nt: np.ndarray, ft: np.ndarray, mu_eq: float, tau_eq: np.ndarray
                 ) -> tuple[float, np.ndarray]:
        nw = self.nw
        # E·τ = b with |τ_j| ≤ τ_max,j is possible only if |b| ≤ Σ|E_j|·τ_max,j.
        finite, within = finite_and_driven(np.atleast_2d(t.E), lim[None], np.array([b]),
                                           N0[None], f0[None], Nt[None], ft[None])
        if not (finite[0] and within[0]):
            return math.inf, np.zeros(nw)
        scale = max(1.0, float(np.abs(N0).max()))
        if math.isfinite(mu_eq):  # equal torques meet eq. 54, the floor and the motors
            tau, viol = tau_eq, 0.0
        else:
            tau, viol = self._phase1(t, b, lim, N0, Nt)
            if viol > 1e-7 * scale:
                return math.inf, tau
        slack = viol + 1e-9 * scale
        hi, _ = self._ratio(tau, N0, f0, Nt, ft, tol=2 * slack)
        # No finite ratio yet (a wheel at zero load that needs friction): trial λ from 10 up,
        # until some τ beats one (or none does up to 1e6: then no friction suffices). The same
        # from START_RATIO for a ratio above it (a wheel barely loaded: at λ = 1e15 the step
        # LP's rows lose f to rounding and it "certifies" the start).
        found = hi <= START_RATIO
        if not found:
            hi = START_RATIO if math.isfinite(hi) else 10.0
        # Each LP at λ just below the best ratio found: is there τ with |f_j| − λ·N_j < 0 for
        # every wheel? Its rows are divided by N_j at the last τ (positive, so the answer is
        # the same; the τ it returns is then balanced, and the steps converge superlinearly:
        # Crouzeix, Ferland and Schaible). If not, the best ratio is μ_req to 1e-7 (relative,
        # certified); if so, its τ is better and the next step starts from it.
        N = N0 + Nt @ tau
        for _ in range(200):
            lam = hi * (1 - 1e-7)
            d = np.maximum(N, 1e-3 * scale)
            lp = step_lps(self.N_min, np.array([lam]), d[None], np.array([slack]),
                          np.array([b]), lim[None], t.E[None], N0[None], f0[None], Nt[None],
                          ft[None])
            x = self.solve_lp("step", {k: v[0] for k, v in lp.items()})
            new, Nn = self._ratio(x[:nw], N0, f0, Nt, ft, tol=2 * slack)
            if x[nw] >= -_LP_TOL or not new < lam:
                if found:
                    return hi, tau
                if hi >= 1e6:
                    return math.inf, tau
                hi *= 10.0
                continue
            hi, tau, N, found = new, x[:nw], Nn, True
        raise SolverError("μ_req did not converge in 200 LP steps")


# ---- along a route ---------------------------------------------------------------------------

@dataclass(frozen=True)
class FrictionProfile:
    """μ_req along a route.

    Attributes
    ----------
    s : ndarray
        Reference positions of the states (the reference wheel's path parameter), m, in
        route order; one-sided kink states included.
    optimal, equal : ndarray
        μ_req at each state (inf: no torques meet the floor and the motor limits).
    states : ndarray (n, nc)
        The coordinates of each state.
    kind : tuple of str
        'sample', or '<wheel> before kink k' / '<wheel> after kink k'.
    speed : float
        m/s (0: quasi-static).
    """

    s: np.ndarray
    optimal: np.ndarray
    equal: np.ndarray
    states: np.ndarray
    kind: tuple[str, ...]
    speed: float
    tau_optimal: np.ndarray = field(repr=False, default=None)
    tau_equal: np.ndarray = field(repr=False, default=None)
    #: One-sided kink states that could not be placed (their maxima are the samples').
    skipped: tuple[SkippedKink, ...] = ()
    #: mode → per state, what binds where μ_req is infinite (:mod:`.causes`).
    causes: dict[str, list[tuple[Binding, ...]]] = field(repr=False, default=None)

    def infeasible(self, mode: str) -> list[Stretch]:
        """The stretches where no torques of ``mode`` meet the limits, with what binds."""
        if self.causes is None:
            return []
        return stretches(self.s, self.causes[mode])

    def worst(self, mode: str) -> tuple[float, float, int]:
        """(route maximum, reference position of the worst state, its index)."""
        v = getattr(self, mode)
        i = int(np.argmax(np.where(np.isnan(v), -np.inf, v)))
        return float(v[i]), float(self.s[i]), i

    def summary(self) -> dict[str, dict[str, float | str]]:
        """``{mode: {"max": .., "at": .., "state": kind}}`` (inf becomes the string "inf")."""
        out = {}
        for m in MODES:
            mx, at, i = self.worst(m)
            out[m] = {"max": mx if math.isfinite(mx) else "inf", "at": at,
                      "state": self.kind[i]}
        return out


def exact_model(model: RoverModel) -> RoverModel:
    """The model on the exact path (kinks with one-sided tangents), for quasi-static metrics:
    ``model`` itself when its path has no kinks (bumps), else built once and kept on it."""
    path = model.kin.path
    if model.exact or not isinstance(path, EnvelopePath) or not path.kinks:
        return model
    cache = model.__dict__.setdefault("_exact", {})
    if "model" not in cache:
        cache["model"] = RoverModel(model.rover, model.terrain, exact=True)
    return cache["model"]


def friction_profile(model: RoverModel, theta: np.ndarray | None = None, speed: float = 0.0,
                     step: float = 1e-3, route: tuple[float, float] | None = None,
                     N_min: float | None = None, progress: Any = None,
                     n_points: int | None = None, c0: np.ndarray | None = None
                     ) -> FrictionProfile:
    """μ_req at every state of a route, both torque modes, exact at kinks of the path.

    Parameters
    ----------
    model : RoverModel
        The rover on its terrain (the exact path is used: :func:`exact_model`).
    theta : ndarray, optional
        Parameter values (default: the description's).
    speed : float
        Constant speed u, m/s (u̇ = 0); 0 for quasi-static.
    step : float
        Spacing of the reference position, m.
    route : (float, float), optional
        Default: the model's route.
    N_min : float, optional
        Least normal force, N (default: the description's).
    n_points : int, optional
        States on the route (instead of ``step``).
    c0 : ndarray, optional
        Warm start of the first assembly (selects the branch).

    Returns
    -------
    FrictionProfile

    Raises
    ------
    AssemblyError
        Where the linkage cannot be assembled.
    """
    # Quasi-static: the exact path, its kinks as one-sided states. At speed a sharp corner of
    # the exact path is an impact, which a constant-speed rigid model cannot carry: the
    # smoothed path (the dynamic model's, within the terrain's smoothing) is used.
    m = exact_model(model) if speed == 0 else model
    th = m.theta0 if theta is None else np.asarray(theta, dtype=float)
    kin = m.kin
    lo, hi = route if route is not None else kin.route(th)
    n = n_points if n_points is not None else max(int(math.ceil((hi - lo) / step)), 1) + 1
    xs = np.linspace(lo, hi, n)
    try:
        C = kin.march(xs, th, c0, progress=progress)
    except AssemblyError:
        if speed != 0:
            raise
        # A dead point of the reference wheel (it would have to stop or back up while the
        # linkage moves on): at rest neither the states nor μ_req depend on which wheel's
        # position parameterizes the crossing, so it goes on through them by another wheel's.
        return _profile_through_dead_points(m, th, xs, c0, N_min)
    S, CC, kinds, skipped = with_kink_states(m, th, xs, C)
    opt, eq, to, te, why = _needs(m, th, CC, speed, N_min)
    return _told(FrictionProfile(S, opt, eq, CC, tuple(kinds), float(speed), to, te,
                                 tuple(skipped), why))


def _profile_through_dead_points(m: RoverModel, th: np.ndarray, xs: np.ndarray,
                                 c0: np.ndarray | None, N_min: float | None
                                 ) -> FrictionProfile:
    """The quasi-static profile of a crossing whose reference wheel has dead points.

    The states are those of :func:`~rover_opt.analysis.crossing.march_through_dead_points`,
    in march order. Each state is evaluated with the model of the wheel that marched it (the
    equation of motion at rest is the balance E·τ = b scaled by a non-zero factor, so μ_req is
    the same), and every kink a wheel crosses gets its one-sided states as in
    :func:`friction_profile`. The reference positions ``s`` of the profile then run backwards
    where the reference wheel backs up.
    """
    names = m.rover.wheel_names
    ref0 = m.rover.ref_index
    segments = march_through_dead_points(m, th, xs, c0)
    S, CC, kinds, parts, skipped = [], [], [], [], []
    for k, (p, states) in enumerate(segments):
        mp = reparameterized(m, names[p])
        # A segment starts at the last state of the one before: there for the kinks crossed
        # in between, evaluated once.
        full = np.array(states)
        _, allc, kind, sk = with_kink_states(mp, th, full[:, p], full, first=1 if k else 0)
        skipped += sk
        parts.append(_needs(mp, th, allc, 0.0, N_min))
        S += list(allc[:, ref0])
        CC.append(allc)
        kinds += [kd if p == ref0 else f"{kd}, marched by {names[p]}" for kd in kind]
    opt, eq, to, te = (np.concatenate(a) for a in zip(*[p[:4] for p in parts], strict=True))
    why = {mode: [c for p in parts for c in p[4][mode]] for mode in MODES}
    return _told(FrictionProfile(np.array(S), opt, eq, np.vstack(CC), tuple(kinds), 0.0,
                                 np.array(to), np.array(te), tuple(skipped), why))


def _told(prof: FrictionProfile) -> FrictionProfile:
    """``prof``, after warning of the kink states it could not place and what they may change
    (:func:`~rover_opt.analysis.causes.skipped_kink_warning`)."""
    if prof.skipped:
        log.warning("%s", skipped_kink_warning(prof))
    return prof

def _needs(m: RoverModel, th: np.ndarray, C: np.ndarray, speed: float, N_min: float | None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    """μ_req (optimal, equal), their torques at states ``C`` with ``m``'s terms, and what
    binds where μ_req is infinite."""
    solver = FrictionSolver(m, N_min)
    T = m.evaluate_route(C, th)
    opt, eq, to, te = solver.route(T, speed)
    u = np.full(len(T), float(speed))
    return opt, eq, to, te, route_causes(solver, T, u, np.zeros(len(T)), opt, eq,
                                         m.rover.wheel_names)


__all__ = ["FrictionNeed", "FrictionProfile", "FrictionSolver", "MODES", "exact_model",
           "friction_profile"]
