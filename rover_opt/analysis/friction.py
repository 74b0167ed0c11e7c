"""The field's metrics (docs/model.md §11): the friction a rover needs and the highest step
it climbs.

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
its own state, so the route maximum is exact rather than sampled. At a speed the smoothed path
is used (at a sharp corner the exact path would be an impact).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.errors import AssemblyError, SolverError
from rover_opt.core.util import quiet_stdout, raise_if_interrupted
from rover_opt.rover.dynamics import RoverModel, Terms
from rover_opt.rover.traction import motor_limits

MODES = ("optimal", "equal")
log = logging.getLogger("rover_opt")
KINK_EPS = 1e-9      # m: a one-sided state sits this far from its kink along the wheel's path
_LP_TOL = 1e-10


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

    def at(self, t: Terms, u: float = 0.0, udot: float = 0.0) -> FrictionNeed:
        """μ_req at a state with terms ``t`` moving at ``u`` (m/s) with acceleration ``udot``."""
        lim = motor_limits(self.n, self.motors, t, u)
        b = t.required_drive(u, udot)
        N0 = t.Nx0 + t.Nx2 * u**2
        f0 = t.fx0 + t.fx2 * u**2
        Nt, ft = np.atleast_2d(t.Ntau), np.atleast_2d(t.ftau)
        mu_eq, tau_eq = self._equal(t, b, lim, N0, f0, Nt, ft)
        with quiet_stdout():  # qpOASES prints its errors even at printLevel none
            mu_opt, tau_opt = self._optimal(t, b, lim, N0, f0, Nt, ft)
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

    def _optimal(self, t: Terms, b: float, lim: np.ndarray, N0: np.ndarray, f0: np.ndarray,
                 Nt: np.ndarray, ft: np.ndarray) -> tuple[float, np.ndarray]:
        nw = self.nw
        # E·τ = b with |τ_j| ≤ τ_max,j is possible only if |b| ≤ Σ|E_j|·τ_max,j (beside a
        # wall at speed, b can be 1e30: no LP should see that).
        data = np.concatenate([[b], N0, f0, np.ravel(Nt), np.ravel(ft), t.E])
        if not np.all(np.isfinite(data)) or abs(b) > float(np.abs(t.E) @ lim) * (1 + 1e-9):
            return math.inf, np.zeros(nw)
        scale = max(1.0, float(np.abs(N0).max()))
        # Phase 1: x = [τ, e+, e−, s_N]; min e+ + e− + Σ s_N (N): zero when feasible.
        A = np.zeros((1 + nw, 2 * nw + 2))
        A[0, :nw] = t.E
        A[0, nw:nw + 2] = [1.0, -1.0]
        A[1:, :nw] = Nt
        A[1:, nw + 2:] = np.eye(nw)
        lba = np.concatenate([[b], self.N_min - N0])
        uba = np.concatenate([[b], np.full(nw, np.inf)])
        g = np.concatenate([np.zeros(nw), np.ones(nw + 2)])
        lbx = np.concatenate([-lim, np.zeros(nw + 2)])
        ubx = np.concatenate([lim, np.full(nw + 2, np.inf)])
        args1 = dict(g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        _scale_rows(args1, keep=0)
        sol = self.lp1(**args1)
        raise_if_interrupted()  # CasADi turns a Ctrl-C inside the solver into a failure
        if not self.lp1.stats()["success"]:
            sol = self._fallback("phase1", **args1)
        x = np.asarray(sol["x"]).ravel()
        viol = abs(x[nw] - x[nw + 1]) + float(np.sum(x[nw + 2:]))
        if viol > 1e-7 * scale:
            return math.inf, x[:nw]
        tau = x[:nw]
        slack = viol + 1e-9 * scale
        hi, _ = self._ratio(tau, N0, f0, Nt, ft, tol=2 * slack)
        # No finite ratio yet (a wheel at zero load that needs friction): trial λ from 10 up,
        # until some τ beats one (or none does up to 1e6: then no friction suffices).
        found = math.isfinite(hi)
        if not found:
            hi = 10.0
        # Each LP at λ just below the best ratio found: is there τ with |f_j| − λ·N_j < 0 for
        # every wheel? Its rows are divided by N_j at the last τ (positive, so the answer is
        # the same; the τ it returns is then balanced, and the steps converge superlinearly:
        # Crouzeix, Ferland and Schaible). If not, the best ratio is μ_req to 1e-7 (relative,
        # certified); if so, its τ is better and the next step starts from it.
        N = N0 + Nt @ tau
        for _ in range(200):
            lam = hi * (1 - 1e-7)
            d = np.maximum(N, 1e-3 * scale)
            A2 = np.zeros((1 + 3 * nw, nw + 1))
            A2[0, :nw] = t.E
            A2[1:1 + nw, :nw] = Nt
            A2[1 + nw:1 + 2 * nw, :nw] = ft - lam * Nt
            A2[1 + nw:1 + 2 * nw, nw] = -d
            A2[1 + 2 * nw:, :nw] = -ft - lam * Nt
            A2[1 + 2 * nw:, nw] = -d
            # Phase 1 met eq. 54 and the floor to ``slack``: so may this LP (else it can be
            # infeasible by a rounding).
            lba2 = np.concatenate([[b - slack], self.N_min - N0 - slack, np.full(2 * nw, -np.inf)])
            uba2 = np.concatenate([[b + slack], np.full(nw, np.inf), -(f0 - lam * N0),
                                   f0 + lam * N0])
            g2 = np.zeros(nw + 1)
            g2[nw] = 1.0
            args = dict(g=g2, a=A2, lba=lba2, uba=uba2, lbx=np.concatenate([-lim, [-1e9]]),
                        ubx=np.concatenate([lim, [1e9]]))
            _scale_rows(args)
            sol = self.lp2(**args)
            raise_if_interrupted()
            if not self.lp2.stats()["success"]:
                sol = self._fallback("step", **args)
            x = np.asarray(sol["x"]).ravel()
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


def _scale_rows(args: dict, keep: int | None = None) -> None:
    """Divide each row of ``a`` and its bounds by the row's largest entry (rows of eq. 54 and
    of the forces differ by orders of magnitude near a wall); row ``keep`` stays as it is
    (its slack columns are priced in its own units)."""
    A = args["a"]
    s = np.abs(A).max(axis=1)
    s[s == 0] = 1.0
    if keep is not None:
        s[keep] = 1.0
    args["a"] = A / s[:, None]
    args["lba"] = args["lba"] / s
    args["uba"] = args["uba"] / s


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
    skipped: tuple[str, ...] = ()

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
    from rover_opt.ground.path import EnvelopePath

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
    S, CC, kinds, skipped = _with_kink_states(m, th, xs, C)
    opt, eq, to, te = _needs(m, th, CC, speed, N_min)
    return FrictionProfile(S, opt, eq, CC, tuple(kinds), float(speed), to, te, tuple(skipped))


def _with_kink_states(m: RoverModel, th: np.ndarray, xs: np.ndarray, C: np.ndarray,
                      first: int = 0) -> tuple[np.ndarray, np.ndarray, list[str], list[str]]:
    """States ``C[first:]`` (reference positions ``xs``) with the one-sided states of every
    kink crossed along ``C`` merged in, in route order: positions, states, kinds, skipped."""
    extra_s, extra_c, extra_k, skipped = _kink_states(m, th, xs, C)
    S, CC = xs[first:], C[first:]
    kinds = ["sample"] * len(S)
    if extra_s:
        S = np.concatenate([S, extra_s])
        CC = np.vstack([CC, np.array(extra_c)])
        kinds += extra_k
        order = np.argsort(S, kind="stable")
        S, CC, kinds = S[order], CC[order], [kinds[i] for i in order]
    return S, CC, kinds, skipped


def _needs(m: RoverModel, th: np.ndarray, C: np.ndarray, speed: float, N_min: float | None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """μ_req (optimal, equal) and their torques at states ``C`` with ``m``'s terms."""
    T = m.evaluate_route(C, th)
    solver = FrictionSolver(m, N_min)
    opt, eq = np.empty(len(C)), np.empty(len(C))
    to, te = np.empty((len(C), m.nw)), np.empty((len(C), m.nw))
    for i in range(len(C)):
        raise_if_interrupted()
        need = solver.at(T.at(i), speed)
        opt[i], eq[i], to[i], te[i] = need.optimal, need.equal, need.tau_optimal, need.tau_equal
    return opt, eq, to, te


def reparameterized(model: RoverModel, wheel: str) -> RoverModel:
    """``model`` with ``wheel``'s path position as the coordinate that parameterizes the
    crossing (the same states; at rest the same μ_req), built once and kept on the model."""
    import dataclasses

    if wheel == model.rover.reference_wheel:
        return model
    cache = model.__dict__.setdefault("_by_wheel", {})
    if wheel not in cache:
        cache[wheel] = RoverModel(dataclasses.replace(model.rover, reference_wheel=wheel),
                                  model.terrain, exact=model.exact)
    return cache[wheel]


def _profile_through_dead_points(m: RoverModel, th: np.ndarray, xs: np.ndarray,
                                 c0: np.ndarray | None, N_min: float | None
                                 ) -> FrictionProfile:
    """The quasi-static profile of a crossing whose reference wheel has dead points.

    The linkage is marched by one wheel's path position at a time, in steps of the route's
    spacing: the reference wheel's first; where the wheel marching it cannot advance (a
    dead point), a wheel that moves forward there takes over (the fastest that can take a
    step). The
    crossing ends when the reference wheel reaches the end of its route; it takes over again
    wherever it moves forward and can step. Each state is evaluated with the model of the
    wheel that marched it (the equation of motion at rest is the balance E·τ = b scaled by a
    non-zero factor, so μ_req is the same), and every kink a wheel crosses gets its one-sided
    states as in :func:`friction_profile`. The reference positions ``s`` of the profile then
    run backwards where the reference wheel backs up: the states are in march order.
    """
    names = m.rover.wheel_names
    ref0 = m.rover.ref_index
    h = float(xs[1] - xs[0])
    end = float(xs[-1])
    p = ref0
    c = m.kin.assemble(float(xs[0]), th, c0)
    segments: list[tuple[int, list[np.ndarray]]] = [(p, [c])]
    max_states = 20 * len(xs)
    count = 1
    while c[ref0] < end:
        raise_if_interrupted()
        G = reparameterized(m, names[p]).kin.rates(c, th) if p != ref0 else None
        if G is not None and G[ref0] > 0.2 * G[p]:
            # The reference wheel moves forward again, well clear of its dead point (at a
            # fifth of the marching wheel's pace or more): it takes over when it can step.
            try:
                nxt = m.kin._advance(c, float(c[ref0]), min(float(c[ref0]) + h, end), th)
            except AssemblyError:
                pass
            else:
                p = ref0
                segments.append((p, [c]))
                c = nxt
                segments[-1][1].append(c)
                count += 1
                continue
        mp = reparameterized(m, names[p])
        target = c[p] + h
        if p == ref0:
            target = min(target, end)
        try:
            c = mp.kin._advance(c, float(c[p]), float(target), th)
        except AssemblyError:
            # The others, fastest first by the rates on this side (past a kink of a path the
            # order may change: each is tried for one step).
            G = mp.kin.rates(c, th)[: m.nw]
            # Only wheels moving forward: marching one that moves back would turn round.
            for q in sorted((j for j in range(m.nw) if j != p and G[j] > 0),
                            key=lambda j: -G[j]):
                mq = reparameterized(m, names[q])
                try:
                    nxt = mq.kin._advance(c, float(c[q]), float(c[q] + h), th)
                except AssemblyError:
                    continue
                p = q
                segments.append((p, [c]))
                c = nxt
                break
            else:
                raise  # no wheel can move on: the linkage is stuck here
        segments[-1][1].append(c)
        count += 1
        if count > max_states:
            raise AssemblyError("march", float(c[ref0]), f"{max_states} states without the "
                                "reference wheel reaching the end of its route",
                                source=m.rover.source, ref_name=m.kin.position_name)
    S, CC, kinds, parts, skipped = [], [], [], [], []
    for k, (p, states) in enumerate(segments):
        mp = reparameterized(m, names[p])
        # A segment starts at the last state of the one before: there for the kinks crossed
        # in between, evaluated once.
        full = np.array(states)
        _, allc, kind, sk = _with_kink_states(mp, th, full[:, p], full, first=1 if k else 0)
        skipped += sk
        parts.append(_needs(mp, th, allc, 0.0, N_min))
        S += list(allc[:, ref0])
        CC.append(allc)
        kinds += [kd if p == ref0 else f"{kd}, marched by {names[p]}" for kd in kind]
    opt, eq, to, te = (np.concatenate(a) for a in zip(*parts, strict=True))
    return FrictionProfile(np.array(S), opt, eq, np.vstack(CC),
                           tuple(kinds), 0.0, np.array(to), np.array(te), tuple(skipped))


def _kink_states(m: RoverModel, th: np.ndarray, xs: np.ndarray, C: np.ndarray
                 ) -> tuple[list[float], list[np.ndarray], list[str]]:
    """States with a wheel just before and just after each kink of the path it crosses."""
    path = m.kin.path
    kinks = getattr(path, "s_kink", np.empty(0))
    kin = m.kin
    out_s: list[float] = []
    out_c: list[np.ndarray] = []
    out_k: list[str] = []
    skipped: list[str] = []
    names = m.rover.wheel_names
    for j in range(m.nw):
        cj = C[:, j]
        for k, sk in enumerate(kinks):
            hits = np.flatnonzero((cj[:-1] - sk) * (cj[1:] - sk) <= 0)
            for i in hits[:1]:
                for side, tgt in (("before", sk - KINK_EPS), ("after", sk + KINK_EPS)):
                    try:
                        s, c = _place(kin, th, xs[i], C[i], j, tgt)
                    except AssemblyError:
                        skipped.append(f"{names[j]} {side} kink {k + 1}")
                        continue
                    if xs[0] <= s <= xs[-1]:
                        out_s.append(s)
                        out_c.append(c)
                        out_k.append(f"{names[j]} {side} kink {k + 1}")
    if skipped:
        log.warning("μ_req: %d one-sided kink state(s) could not be placed (%s); the route "
                    "maximum there is that of the nearest samples", len(skipped),
                    ", ".join(skipped[:4]))
    return out_s, out_c, out_k, skipped


def _place(kin: Any, th: np.ndarray, s0: float, c0: np.ndarray, j: int, target: float
           ) -> tuple[float, np.ndarray]:
    """The state with wheel j's path parameter at ``target``, by Newton on the reference
    position (dc_j/ds from the rates)."""
    s, c = s0, c0.copy()
    ref = kin.ref
    for _ in range(30):
        c = kin.assemble(s, th, c)
        err = c[j] - target
        if abs(err) < 1e-13 * max(1.0, abs(target)):
            return s, c
        G = kin.rates(c, th)
        ratio = G[j] / G[ref]
        if not np.isfinite(ratio) or abs(ratio) < 1e-12:
            break
        ds = -err / ratio
        s += ds
        c = c + G / G[ref] * ds
    if abs(c[j] - target) < 1e-10:
        return s, c
    raise AssemblyError(f"wheel {j} at its kink", s, "Newton on the reference position")


# ---- climbing ------------------------------------------------------------------------------

@dataclass(frozen=True)
class ClimbResult:
    """The highest sharp step up crossed with μ_req ≤ μ, per torque mode.

    Attributes
    ----------
    height_m : dict
        mode → height, m (``upper_bound_m`` when even the tallest tried step is crossed).
    height_over_r : dict
        mode → height / wheel radius.
    mu : float
    speed : float
    evaluations : list of (height, μ_req optimal, μ_req equal)
    notes : dict
        height → why it was not crossed, where the linkage could not be assembled on it.
    at_limit : dict
        mode → True when the highest step tried (``upper_bound_m``) was crossed.
    """

    height_m: dict[str, float]
    height_over_r: dict[str, float]
    mu: float
    speed: float
    radius: float
    upper_bound_m: float
    evaluations: list[tuple[float, float, float]]
    at_limit: dict[str, bool]
    notes: dict[float, str] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {m: {"height_m": self.height_m[m],
                                   "height_over_r": self.height_over_r[m],
                                   "at_upper_bound": self.at_limit[m]} for m in MODES}
        out.update({"mu": self.mu, "speed_m_s": self.speed, "wheel_radius_m": self.radius,
                    "upper_bound_m": self.upper_bound_m,
                    "evaluations": [{"height_m": h, "mu_required_optimal": _num(a),
                                     "mu_required_equal": _num(b),
                                     **({"not_assembled": self.notes[h]} if h in self.notes
                                        else {})}
                                    for h, a, b in self.evaluations]})
        return out


def _num(v: float) -> float | str:
    return v if math.isfinite(v) else "inf"


def step_need(rover: Any, height: float, speed: float = 0.0, step: float = 2e-3,
              theta: np.ndarray | None = None, smoothing: float = 1e-3,
              notes: dict | None = None) -> tuple[float, float]:
    """Route maxima of μ_req (optimal, equal) over a sharp step up of ``height`` (m) at x = 0:
    inf where the linkage cannot be assembled on it (then ``notes[height]`` says where: no
    wheel can move on there, or a wheel cannot reach the ground). At rest a dead point of the
    reference wheel is marched through by another wheel (:func:`friction_profile`); at a
    speed it counts as not crossed."""
    from rover_opt.ground.features import Step
    from rover_opt.ground.terrain import Terrain

    T = Terrain((Step(float(height), 0.0),), name=f"step {height:g} m", smoothing=smoothing)
    # At rest friction_profile takes the exact path (exact_model); at a speed the smoothed one.
    m = RoverModel(rover, T, exact=speed == 0)
    try:
        prof = friction_profile(m, theta, speed, step)
    except AssemblyError as e:
        if notes is not None:
            notes[float(height)] = str(e).split(": ", 1)[-1]
        return math.inf, math.inf
    return prof.worst("optimal")[0], prof.worst("equal")[0]


def climb_height(rover: Any, mu: float | None = None, speed: float = 0.0, tol: float = 1e-3,
                 upper: float | None = None, theta: np.ndarray | None = None,
                 step: float = 2e-3, progress: Any = None) -> ClimbResult:
    """The highest sharp step up the rover crosses with μ_req ≤ ``mu``, by bisection, for both
    torque modes.

    Parameters
    ----------
    rover : RoverDescription
    mu : float, optional
        Friction coefficient (default: the description's).
    speed : float
        m/s (0: quasi-static).
    tol : float
        Bisection tolerance on the height, m.
    upper : float, optional
        The tallest step tried, m (default 4 wheel radii).
    theta : ndarray, optional
        Parameter values (default: the description's).
    step : float
        Spacing of the reference position along each crossing, m.

    Returns
    -------
    ClimbResult
        The heights assume μ_req grows with the step height (it does for the rovers shipped:
        each evaluation is listed in ``evaluations`` to check).
    """
    names = list(rover.parameters)
    th = np.array(list(rover.parameters.values()), float) if theta is None else \
        np.asarray(theta, float)
    r = float(th[names.index(rover.wheel_radius)])
    mu = rover.ground.mu if mu is None else float(mu)
    hi_lim = 4 * r if upper is None else float(upper)
    cache: dict[float, tuple[float, float]] = {}
    notes: dict[float, str] = {}

    def need(h: float) -> tuple[float, float]:
        if h not in cache:
            cache[h] = step_need(rover, h, speed, step, th, notes=notes)
            if progress is not None:
                progress(h, cache[h])
        return cache[h]

    heights: dict[str, float] = {}
    at_limit: dict[str, bool] = {}
    for k, mode in enumerate(MODES):
        lo, hi = 0.0, hi_lim
        if mode == "equal" and heights["optimal"] < hi_lim:
            # Equal torques are among all torques: they climb no higher.
            hi = heights["optimal"]
            if need(hi)[k] <= mu:
                heights[mode], at_limit[mode] = hi, False
                continue
        elif need(hi)[k] <= mu:
            heights[mode], at_limit[mode] = hi, True
            continue
        at_limit[mode] = False
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            if need(mid)[k] <= mu:
                lo = mid
            else:
                hi = mid
        heights[mode] = lo
    evals = sorted((h, a, b) for h, (a, b) in cache.items())
    return ClimbResult(heights, {m: heights[m] / r for m in MODES}, mu, float(speed), r,
                       hi_lim, evals, at_limit, notes)


__all__ = ["ClimbResult", "FrictionNeed", "FrictionProfile", "FrictionSolver", "MODES",
           "climb_height", "exact_model", "friction_profile", "reparameterized", "step_need"]
