"""The design NLP (DESIGN.md §6): link lengths, spring and other parameters as decision
variables of one CasADi NLP over the route, solved by Ipopt.

Decision vector, in this order (``DesignProblem.layout`` gives the slices):

1. ``d``: the free design parameters, scaled (θ_k = scale_k·d_k), in the study's order;
2. per route node i = 0…n−1 (columns of matrices): ``c_p`` (nc−1 coordinates other than the
   reference abscissa, which is fixed at the node), ``G_p``, ``H_p`` (rates dc/dσ and
   d²c/dσ² of those coordinates) and ``Gn_p`` (nc−1)×nw (rates for the virtual normal speeds),
   tied by the closure equations Φ = 0, Φ_c·G = 0, Φ_c·H + (∂(Φ_c·G)/∂c)·G = 0 and
   Φ_c·Gn + Φ_ζ = 0 (DESIGN.md §4: G as unknowns rather than a symbolic solve);
3. ``tau``: nw wheel torques per node, N·m;
4. ``T_peak``: the epigraph variable of the peak-torque objective (only when it is used).

At every node the equation of motion holds at constant speed (u̇ = 0) and the contact,
motor and geometric inequalities are ``g(·) ≥ 0``. The problem is built with the verbs of
CasADi's Opti (variable, subject_to, minimize, solve).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from .dynamics import GRAVITY, RoverModel
from .kinematics import CSE
from .util import quiet_stdout

OBJECTIVES = ("energy", "peak_torque", "cg_straightness")


@dataclass(frozen=True)
class DesignVariable:
    """One design parameter: ``free`` ones are decision variables within [lower, upper]."""

    name: str
    initial: float
    lower: float = -math.inf
    upper: float = math.inf
    free: bool = True


@dataclass(frozen=True)
class Limits:
    """Constraint settings (None disables a constraint). Units: N, m, degrees."""

    N_min: float = 0.0
    mu: float = 0.6
    motor: bool = True
    clearance: float | None = 0.02
    wheel_gap: float | None = 0.005
    transmission_deg: float | None = 20.0
    spring_min: float | None = None
    spring_max: float | None = None
    max_length: float | None = None
    max_height: float | None = None
    rate_factor: float | None = 3.0
    continuity: float = 2e-3

    def tightened(self, frac: float, load: float) -> Limits:
        """Limits backed off by a fraction so that a design that meets them at the nodes
        also meets the originals between nodes (the verification uses the originals).
        ``load`` (N) scales the back-off of N_min."""
        def shrink(v: float | None) -> float | None:
            return None if v is None else v * (1 - frac)

        def grow(v: float | None, floor: float) -> float | None:
            return None if v is None else v + frac * max(abs(v), floor)

        return replace(self, N_min=self.N_min + frac * load, mu=self.mu * (1 - frac),
                       clearance=grow(self.clearance, 0.1), wheel_gap=grow(self.wheel_gap, 0.1),
                       transmission_deg=grow(self.transmission_deg, 10.0),
                       spring_min=grow(self.spring_min, 0.1), spring_max=shrink(self.spring_max),
                       max_length=shrink(self.max_length), max_height=shrink(self.max_height))


@dataclass
class NodeModel:
    """``node``: one route node's equalities, inequalities and objective pieces (SX)."""

    node: ca.Function
    ineq_names: list[str]
    n_eq: int
    eq_names: list[str] = field(default_factory=list)


def build_node(model: RoverModel, limits: Limits, speed: float, branch: dict[str, float]
               ) -> NodeModel:
    """Build the per-node function ``(cp, Gp, Hp, Gnp, tau, s, theta) -> eq, ineq, power,
    cg, rho, tau_phys``. ``branch`` holds the sign of each transmission cross product on the
    reference branch."""
    kin, R = model.kin, model.rover
    nc, nw, ref = model.nc, model.nw, kin.ref
    unk = kin.unknown
    th = ca.SX.sym("theta", len(model.theta0))
    s = ca.SX.sym("s")
    cp, Gp, Hp = (ca.SX.sym(n, nc - 1) for n in ("cp", "Gp", "Hp"))
    Gnp = ca.SX.sym("Gnp", nc - 1, nw)
    tau = ca.SX.sym("tau", nw)

    def full(xp: Any, xr: Any) -> Any:
        parts = [None] * nc
        for k, i in enumerate(unk):
            parts[i] = xp[k]
        parts[ref] = xr
        return ca.vertcat(*parts)

    c = full(cp, s)
    phi, Jp, Js, Jz, g_s, dg_s = kin.closure(c, th)
    G = full(Gp, g_s)
    H = full(Hp, dg_s)
    # Virtual normal speeds leave the reference abscissa unchanged: that row of Gn is zero.
    Gn = ca.vertcat(*[Gnp[unk.index(i), :] if i != ref else ca.SX.zeros(1, nw)
                      for i in range(nc)])
    jt = kin.closure_rate(c, G, th)
    eq = [phi, ca.mtimes(Jp, Gp) + Js * g_s, ca.mtimes(Jp, Hp) + Js * dg_s + jt,
          ca.vec(ca.mtimes(Jp, Gnp) + Jz)]
    Mr, Nr, Wr, kKr, Er = model.kane_rows(c, G, H, Gn, th)
    u = speed
    Q = Nr * u**2 + GRAVITY * Wr + kKr - ca.mtimes(Er, tau)
    eq.append(-Q[0])  # eq. 54 at u̇ = 0: τ·E = N·u² + g·W + kK
    Nf, ff = Q[1:1 + nw], Q[1 + nw:]
    E = Er[0, :].T
    n = ca.DM(model.counts)
    ineq, names = [], []

    def add(expr: Any, name: str) -> None:
        ineq.append(expr)
        names.append(name)

    wn = R.wheel_names
    for j in range(nw):
        add(Nf[j] - limits.N_min, f"normal force {wn[j]}")
        add(limits.mu * Nf[j] - ff[j], f"friction {wn[j]} (forward)")
        add(limits.mu * Nf[j] + ff[j], f"friction {wn[j]} (backward)")
    if limits.motor:
        mo = R.motors
        for j in range(nw):
            lim = n[j] * mo.stall_torque * (1 - ca.sqrt((E[j] * u) ** 2 + 1e-12) / mo.no_load_speed)
            add(lim - tau[j], f"motor {wn[j]} (+)")
            add(lim + tau[j], f"motor {wn[j]} (-)")
    P = kin.points_fun(c, th)
    pidx = {p: i for i, p in enumerate(kin.point_names)}
    r = th[R.parameter_names.index(R.wheel_radius)]
    if limits.clearance is not None:
        for p in R.checks.clearance_points:
            xy = P[:, pidx[p]]
            add(xy[1] - model.terrain.y(xy[0]) - limits.clearance, f"clearance {p}")
    if limits.wheel_gap is not None:
        cen = {w.name: P[:, pidx[w.centre]] for w in R.wheels}
        for a, b in R.checks.same_track:
            d = cen[a] - cen[b]
            add(ca.dot(d, d) - (2 * r + limits.wheel_gap) ** 2, f"wheel gap {a}-{b}")
    if limits.transmission_deg is not None:
        smin = math.sin(math.radians(limits.transmission_deg))
        for a, j, b in R.checks.transmission:
            u1, u2 = P[:, pidx[a]] - P[:, pidx[j]], P[:, pidx[b]] - P[:, pidx[j]]
            cr = (u1[0] * u2[1] - u1[1] * u2[0]) / (ca.norm_2(u1) * ca.norm_2(u2))
            add(branch[j] * cr - smin, f"transmission angle at {j}")
    for sp in R.springs:
        L = ca.norm_2(P[:, pidx[sp.b]] - P[:, pidx[sp.a]])
        if limits.spring_min is not None:
            add(L - limits.spring_min, f"spring {sp.name} stroke (min)")
        if limits.spring_max is not None:
            add(limits.spring_max - L, f"spring {sp.name} stroke (max)")
    if limits.max_length is not None:
        rear, front = P[:, pidx[R.wheels[0].centre]], P[:, pidx[R.wheels[-1].centre]]
        add(limits.max_length - (front[0] - rear[0] + 2 * r), "envelope length")
    if limits.max_height is not None:
        pts = sorted({p for ln in R.links for p in ln})
        for p in pts:
            xy = P[:, pidx[p]]
            add(limits.max_height - (xy[1] - model.terrain.y(xy[0])), f"envelope height {p}")
    cg, _ = model.cg(c, th)
    power = R.motors.loss_coefficient * ca.sum1(tau**2 / n)
    rho = 1 / g_s
    eqv = ca.vertcat(*eq)
    node = ca.Function("node", [cp, Gp, Hp, Gnp, tau, s, th],
                       [eqv, ca.vertcat(*ineq), power, cg, rho, tau / n],
                       ["cp", "Gp", "Hp", "Gnp", "tau", "s", "theta"],
                       ["eq", "ineq", "power", "cg", "rho", "tau_phys"], CSE)
    k = len(kin.sym.phi_names)
    eq_names = ([f"closure {nm}" for nm in kin.sym.phi_names]
                + [f"rate G ({nm})" for nm in kin.sym.phi_names]
                + [f"rate H ({nm})" for nm in kin.sym.phi_names]
                + [f"rate Gn_{w} ({nm})" for w in wn for nm in kin.sym.phi_names]
                + ["equation of motion (eq. 54)"])
    assert len(eq_names) == eqv.shape[0] == 3 * k + k * nw + 1
    return NodeModel(node, names, eqv.shape[0], eq_names)


@dataclass
class DesignResult:
    """Outcome of :meth:`DesignProblem.solve`.

    Attributes
    ----------
    success : bool
        True only for Ipopt's Solve_Succeeded.
    status : str
        Ipopt's return status.
    cost : float
        Objective value (weights times objectives normalized by the initial design's values).
    design : dict
        All parameter values, free and fixed.
    theta : ndarray
        The same in the description's order.
    objectives : dict
        energy (J), peak_torque (N·m per physical wheel), cg_straightness (m RMS) at the nodes.
    stats : dict
        iterations, solve_seconds, build_seconds, return_status, problem size.
    binding : list of str
        The most violated constraints (unsuccessful run) or the active ones (optimal run).
    """

    success: bool
    status: str
    cost: float
    design: dict[str, float]
    theta: np.ndarray
    objectives: dict[str, float]
    stats: dict[str, Any]
    binding: list[str] = field(default_factory=list)
    x: np.ndarray | None = None
    design_gradient: dict[str, float] = field(default_factory=dict)


class DesignProblem:
    """The design NLP for one model, route and set of limits, built once, solved many times.

    Every node carries its own copy of the free design vector ``d`` and of the CG line's end
    points ``a``, ``b``, tied by linear consensus rows. The Hessian of the Lagrangian is then
    block-diagonal over nodes, so it and the constraint Jacobian are assembled from one
    small symbolic per-node function evaluated with ``map`` (exact second derivatives at a
    fraction of the cost of differentiating the whole graph).

    Node block x_i (``layout``): cp (nc−1), Gp (nc−1), Hp (nc−1), Gnp ((nc−1)·nw,
    column-major), tau (nw), d (n_free, scaled), a (2), b (2). The full vector is
    [x_0 … x_{n−1}, T_peak].

    Parameters
    ----------
    model : RoverModel
    variables : list of DesignVariable
        Parameters the study names; those not listed keep the model's values.
    xs : ndarray
        Reference wheel contact abscissas of the nodes, m.
    speed : float
        Drive speed, m/s.
    limits : Limits
    """

    def __init__(self, model: RoverModel, variables: list[DesignVariable], xs: np.ndarray,
                 speed: float, limits: Limits):
        t0 = time.perf_counter()
        self.model, self.xs, self.speed, self.limits = model, np.asarray(xs, float), speed, limits
        names = model.rover.parameter_names
        for v in variables:
            if v.name not in names:
                raise ValueError(f"{v.name!r} is not a parameter of the rover")
        self.variables = variables
        self.free = [v for v in variables if v.free]
        theta_init = model.theta0.copy()
        for v in variables:
            theta_init[names.index(v.name)] = v.initial
        self.theta_init = theta_init
        self.scale = np.array([max(abs(v.initial), 1e-2) for v in self.free])
        self.free_idx = [names.index(v.name) for v in self.free]
        self._initial_guess()
        self.nodefun = build_node(model, limits, speed, self.branch)
        self._build()
        self.build_seconds = time.perf_counter() - t0

    # ---- layout ----------------------------------------------------------------------------
    def _layout(self) -> dict[str, slice]:
        nc, nw, nf = self.model.nc, self.model.nw, len(self.free)
        sizes = [("cp", nc - 1), ("Gp", nc - 1), ("Hp", nc - 1), ("Gnp", (nc - 1) * nw),
                 ("tau", nw), ("d", nf), ("a", 2), ("b", 2)]
        out, k = {}, 0
        for nm, sz in sizes:
            out[nm] = slice(k, k + sz)
            k += sz
        self.nxn = k
        return out

    def theta_of(self, d: Any) -> Any:
        """Parameter vector from the scaled free design vector."""
        sel = ca.DM.zeros(len(self.theta_init), len(self.free))
        for k, i in enumerate(self.free_idx):
            sel[i, k] = self.scale[k]
        mask = np.ones(len(self.theta_init))
        mask[self.free_idx] = 0
        return ca.DM(self.theta_init * mask) + ca.mtimes(sel, d)

    # ---- initial guess from the simulator ---------------------------------------------------
    def _initial_guess(self) -> None:
        from .traction import TractionController

        m, th = self.model, self.theta_init
        C = m.kin.march(self.xs, th)
        G, H, Gn = (np.asarray(v) for v in m.rates.map(len(C))(C.T, th))
        T = m.evaluate_route(C, th)
        tc = TractionController(m, mu=self.limits.mu, N_min=self.limits.N_min)
        self.init_traction = [tc.solve({k: v[i] for k, v in T.items()}, self.speed)
                              for i in range(len(C))]
        self.C_init = C
        P = m.kin.positions(C[0], th)
        self.branch = {}
        for a, j, b in m.rover.checks.transmission:
            u1, u2 = P[a] - P[j], P[b] - P[j]
            self.branch[j] = float(np.sign(u1[0] * u2[1] - u1[1] * u2[0]))
        self._rates_init = (G, H, Gn)

    def _x0(self) -> np.ndarray:
        m, n = self.model, len(self.xs)
        L = self.layout
        unk, nw = m.kin.unknown, m.nw
        G, H, Gn = self._rates_init
        cg = np.asarray(m.cg.map(n)(self.C_init.T, self.theta_init)[0])
        X = np.zeros((self.nxn, n))
        X[L["cp"]] = self.C_init[:, unk].T
        X[L["Gp"]] = G[unk, :]
        X[L["Hp"]] = H[unk, :]
        for i in range(n):
            X[L["Gnp"], i] = Gn[unk, i * nw:(i + 1) * nw].ravel(order="F")
        X[L["tau"]] = np.array([r.tau for r in self.init_traction]).T
        X[L["d"]] = (self.theta_init[self.free_idx] / self.scale)[:, None]
        X[L["a"]] = cg[:, :1]
        X[L["b"]] = cg[:, -1:]
        peak = np.abs(X[L["tau"]] / m.counts[:, None]).max()
        return np.concatenate([X.ravel(order="F"), [peak]])

    # ---- building --------------------------------------------------------------------------
    def _build(self) -> None:
        m, n = self.model, len(self.xs)
        nw, nc = m.nw, m.nc
        self.layout = L = self._layout()
        nxn = self.nxn
        xi = ca.SX.sym("x", nxn)
        s, w = ca.SX.sym("s"), ca.SX.sym("w")
        Gnp = ca.reshape(xi[L["Gnp"]], nc - 1, nw)
        theta = self.theta_of(xi[L["d"]])
        eq, ineq, power, cg, rho, tphys = self.nodefun.node(
            xi[L["cp"]], xi[L["Gp"]], xi[L["Hp"]], Gnp, xi[L["tau"]], s, theta)
        gn = ca.vertcat(eq, ineq)
        self.n_eq, self.n_in = eq.shape[0], ineq.shape[0]
        E = w * power * rho / self.speed
        Lv = xi[L["b"]] - xi[L["a"]]
        rel = cg - xi[L["a"]]
        dist = (rel[0] * Lv[1] - rel[1] * Lv[0]) / ca.norm_2(Lv)
        C = dist**2 / n
        e = ca.vertcat(xi[L["a"]] - cg, xi[L["b"]] - cg)
        # Derivatives along s of the node's coordinates (dc/ds = ρ·G, d²c/ds² = ρ²·H + ρ·ρ'·G)
        # for the continuity rows that tie consecutive nodes to one branch.
        c_full = ca.vertcat(xi[L["cp"]][: m.kin.ref], s, xi[L["cp"]][m.kin.ref:])
        _, _, _, _, g_s, dg_s = m.kin.closure(c_full, theta)
        rho_s = 1 / g_s
        q = rho_s * xi[L["Gp"]]
        h = rho_s**2 * xi[L["Hp"]] - rho_s**4 * dg_s * xi[L["Gp"]]
        k = nc - 1
        lam_g = ca.SX.sym("lam_g", gn.shape[0])
        lam_e = ca.SX.sym("lam_e", 4)
        wE, wC = ca.SX.sym("wE"), ca.SX.sym("wC")
        wq, wh = ca.SX.sym("wq", k), ca.SX.sym("wh", k)
        lag = (ca.dot(lam_g, gn) + ca.dot(lam_e, e) + wE * E + wC * C + ca.dot(wq, q)
               + ca.dot(wh, h))
        node_val = ca.Function("node_val", [xi, s, w], [gn, E, C, e, tphys, cg, q, h], CSE)
        node_jac = ca.Function("node_jac", [xi, s, w],
                               [ca.jacobian(gn, xi), ca.jacobian(e, xi), ca.gradient(E, xi).T,
                                ca.gradient(C, xi).T, ca.jacobian(q, xi), ca.jacobian(h, xi)],
                               CSE)
        node_hess = ca.Function("node_hess", [xi, s, w, lam_g, lam_e, wE, wC, wq, wh],
                                [ca.triu(ca.hessian(lag, xi)[0])], CSE)
        wts = np.zeros(n)
        ds = np.diff(self.xs)
        wts[:-1] += ds / 2
        wts[1:] += ds / 2
        S_, W_ = ca.DM(self.xs).T, ca.DM(wts).T

        N = n * nxn + 1
        X = ca.MX.sym("X", N)
        Xn = ca.reshape(X[: n * nxn], nxn, n)
        T = X[-1]
        gv, Ev, Cv, ev, tp, cgv, Qv, Hv = node_val.map(n)(Xn, S_, W_)
        zr = list(range(L["d"].start, L["b"].stop))  # consensus rows: d, a, b
        g_cons = ca.vec(Xn[zr, 1:] - Xn[zr, :-1])
        g_end = ca.vertcat(ev[0:2, 0], ev[2:4, n - 1])
        tpv = ca.vec(tp)
        g_peak = ca.vertcat(tpv - T, -tpv - T)
        # Hermite (cubic) step between nodes: a jump to another assembly branch, or a path
        # through a dead point between two nodes, cannot satisfy it.
        D1 = ca.DM(ds).T
        D2 = ca.DM(ds**2 / 12).T
        cpn = Xn[L["cp"], :]
        g_cont = ca.vec(cpn[:, 1:] - cpn[:, :-1]
                        - 0.5 * (Qv[:, :-1] + Qv[:, 1:]) * ca.repmat(D1, k, 1)
                        - (Hv[:, :-1] - Hv[:, 1:]) * ca.repmat(D2, k, 1))
        Etot, Ctot = ca.sum2(Ev), ca.sum2(Cv)
        g_obj = ca.vertcat(Etot, T, Ctot)
        g = ca.vertcat(ca.vec(gv), g_cons, g_end, g_peak, g_cont, g_obj)
        p = ca.MX.sym("p", 3)  # objective weights, already divided by their reference values
        f = p[0] * Etot + p[1] * T + p[2] * Ctot

        # Jacobian of g from per-node blocks; linear rows as constant matrices.
        Jg, Je, gE, gC, Jq, Jh = node_jac.map(n)(Xn, S_, W_)
        ng = gn.shape[0]
        blocks = ca.horzsplit(Jg, nxn)
        J_node = ca.horzcat(ca.diagcat(*blocks), ca.MX(n * ng, 1))
        eb = ca.horzsplit(Je, nxn)
        zero = ca.MX(2, nxn)
        J_end = ca.vertcat(
            ca.horzcat(eb[0][0:2, :], *([zero] * (n - 1)), ca.MX(2, 1)),
            ca.horzcat(*([zero] * (n - 1)), eb[n - 1][2:4, :], ca.MX(2, 1)))
        J_cons, J_peak, J_T = self._linear_jacobians(n, nxn, zr)
        Icp = ca.DM.zeros(k, nxn)
        for r_ in range(k):
            Icp[r_, L["cp"].start + r_] = 1.0
        qb, hb = ca.horzsplit(Jq, nxn), ca.horzsplit(Jh, nxn)
        left = [-Icp - 0.5 * ds[i] * qb[i] - ds[i] ** 2 / 12 * hb[i] for i in range(n - 1)]
        right = [Icp - 0.5 * ds[i] * qb[i + 1] + ds[i] ** 2 / 12 * hb[i + 1]
                 for i in range(n - 1)]
        J_cont = (ca.horzcat(ca.diagcat(*left), ca.MX(k * (n - 1), nxn + 1))
                  + ca.horzcat(ca.MX(k * (n - 1), nxn), ca.diagcat(*right), ca.MX(k * (n - 1), 1)))
        J_obj = ca.vertcat(ca.horzcat(ca.vec(gE).T, ca.MX(1, 1)), J_T.T,
                           ca.horzcat(ca.vec(gC).T, ca.MX(1, 1)))
        J = ca.vertcat(J_node, J_cons, J_end, J_peak, J_cont, J_obj)
        jac_g = ca.Function("jac_g", [X, p], [g, J])

        lam_f = ca.MX.sym("lam_f")
        lg = ca.MX.sym("lam_g", g.shape[0])
        LN = ca.reshape(lg[: n * ng], ng, n)
        o_end = n * ng + len(zr) * (n - 1)
        LE = ca.horzcat(ca.vertcat(lg[o_end:o_end + 2], ca.MX(2, 1)),
                        ca.MX(4, max(n - 2, 0)),
                        ca.vertcat(ca.MX(2, 1), lg[o_end + 2:o_end + 4]))
        o_cont = o_end + 4 + 2 * nw * n
        LC = ca.reshape(lg[o_cont:o_cont + k * (n - 1)], k, n - 1)
        zc = ca.MX(k, 1)
        # Node i appears in continuity rows i (as the left end) and i−1 (as the right end).
        LCl, LCr = ca.horzcat(LC, zc), ca.horzcat(zc, LC)
        Dl, Dr = ca.DM(np.append(ds, 0.0)).T, ca.DM(np.insert(ds, 0, 0.0)).T
        WQ = -0.5 * (LCl * ca.repmat(Dl, k, 1) + LCr * ca.repmat(Dr, k, 1))
        WH = (-LCl * ca.repmat(Dl**2 / 12, k, 1) + LCr * ca.repmat(Dr**2 / 12, k, 1))
        mu_obj = lg[-3:]
        wEv = lam_f * p[0] + mu_obj[0]
        wCv = lam_f * p[2] + mu_obj[2]
        Hb = node_hess.map(n)(Xn, S_, W_, LN, LE, wEv, wCv, WQ, WH)
        Hfull = ca.diagcat(*ca.horzsplit(Hb, nxn), ca.MX(1, 1))
        hess = ca.Function("hess_lag", [X, p, lam_f, lg], [Hfull])
        self.n_cont = k * (n - 1)

        self.nlp_funcs = {"g": ca.Function("g", [X], [g]),
                          "obj": ca.Function("obj", [X], [Etot, T, Ctot]),
                          "node": ca.Function("nodevals", [X], [gv, tp, cgv])}
        self.solver_args = dict(nlp={"x": X, "p": p, "f": f, "g": g}, jac_g=jac_g, hess=hess)
        self._solvers: dict[tuple, ca.Function] = {}
        self.N = N
        # Bounds.
        lbx, ubx = np.full(N, -np.inf), np.full(N, np.inf)
        lo = np.array([v.lower for v in self.free]) / self.scale
        hi = np.array([v.upper for v in self.free]) / self.scale
        for i in range(n):
            base = i * nxn
            lbx[base + L["d"].start: base + L["d"].stop] = lo
            ubx[base + L["d"].start: base + L["d"].stop] = hi
        lbx[-1] = 0.0
        if self.limits.rate_factor is not None:
            # Keep the linkage away from dead points: near one, dc/dσ and d²c/dσ² blow up
            # (a fold of the closure equations), and nodes could straddle a branch switch.
            G, H, _ = self._rates_init
            unk = self.model.kin.unknown
            gmax = self.limits.rate_factor * np.maximum(np.abs(G[unk]).max(axis=1), 1.0)
            hmax = self.limits.rate_factor * np.maximum(np.abs(H[unk]).max(axis=1), 1.0)
            for i in range(n):
                base = i * nxn
                for nm, bound in (("Gp", gmax), ("Hp", hmax)):
                    sl = slice(base + L[nm].start, base + L[nm].stop)
                    lbx[sl], ubx[sl] = -bound, bound
        self.lbx, self.ubx = lbx, ubx
        lbn = np.concatenate([np.zeros(self.n_eq), np.zeros(self.n_in)])
        ubn = np.concatenate([np.zeros(self.n_eq), np.full(self.n_in, np.inf)])
        # Continuity tolerance per interval: the coarser the nodes, the larger the Hermite
        # defect of even the initial (truly continuous) path; a branch jump is O(1) rad.
        g0 = np.asarray(self.nlp_funcs["g"](self._x0())).ravel()
        o = len(g0) - 3 - self.n_cont
        tol_c = np.maximum(self.limits.continuity, 2 * np.abs(g0[o:o + self.n_cont]))
        self.lbg_base = np.concatenate([np.tile(lbn, n), np.zeros(len(zr) * (n - 1) + 4),
                                        np.full(2 * nw * n, -np.inf),
                                        np.full(self.n_cont, -tol_c), np.full(3, -np.inf)])
        self.ubg_base = np.concatenate([np.tile(ubn, n), np.zeros(len(zr) * (n - 1) + 4),
                                        np.zeros(2 * nw * n), np.full(self.n_cont, tol_c),
                                        np.full(3, np.inf)])

    def _linear_jacobians(self, n: int, nxn: int, zr: list[int]):
        """Constant Jacobians of the consensus rows and the peak-torque epigraph rows."""
        m = self.model
        N = n * nxn + 1
        k = len(zr)
        rows, cols, vals = [], [], []
        for i in range(n - 1):
            for r, row in enumerate(zr):
                rows += [i * k + r] * 2
                cols += [(i + 1) * nxn + row, i * nxn + row]
                vals += [1.0, -1.0]
        Jc = ca.DM.triplet(rows, cols, ca.DM(vals), k * (n - 1), N)
        nw = m.nw
        t0 = self.layout["tau"].start
        rows, cols, vals = [], [], []
        for i in range(n):
            for j in range(nw):
                r = i * nw + j
                for sgn, off in ((1.0, 0), (-1.0, nw * n)):
                    rows += [off + r, off + r]
                    cols += [i * nxn + t0 + j, N - 1]
                    vals += [sgn / m.counts[j], -1.0]
        Jp = ca.DM.triplet(rows, cols, ca.DM(vals), 2 * nw * n, N)
        return Jc, Jp, ca.DM.triplet([N - 1], [0], ca.DM([1.0]), N, 1)

    def _solver(self, tol: float, max_iter: int, print_level: int) -> ca.Function:
        key = (tol, max_iter, print_level)
        if key not in self._solvers:
            a = self.solver_args
            opts = {"jac_g": a["jac_g"], "hess_lag": a["hess"], "print_time": False,
                    "ipopt.print_level": print_level, "ipopt.sb": "yes", "ipopt.tol": tol,
                    "ipopt.max_iter": max_iter, "ipopt.mu_strategy": "adaptive",
                    "ipopt.acceptable_iter": 0}
            with quiet_stdout():
                self._solvers[key] = ca.nlpsol("design", "ipopt", a["nlp"], opts)
        return self._solvers[key]

    # ---- solving ---------------------------------------------------------------------------
    def reference_values(self) -> dict[str, float]:
        """Objective values at the initial design (used to normalize the weights)."""
        if not hasattr(self, "_ref"):
            E, T, C = (float(v) for v in self.nlp_funcs["obj"](self._x0()))
            self._ref = {"energy": E, "peak_torque": T, "cg_straightness": math.sqrt(C)}
        return self._ref

    def solve(self, weights: dict[str, float], tol: float = 1e-6, max_iter: int = 500,
              eps_constraints: dict[str, float] | None = None,
              x0: np.ndarray | None = None, print_level: int = 0) -> DesignResult:
        """Minimize Σ_k w_k·J_k/J_k(initial), optionally subject to J_k ≤ ε_k (Pareto sweeps).

        ``x0`` warm-starts from another solution's ``x`` (default: the simulator's initial
        design). Returns a :class:`DesignResult`; ``success`` only for Solve_Succeeded.
        """
        for k in list(weights) + list(eps_constraints or {}):
            if k not in OBJECTIVES:
                raise ValueError(f"unknown objective {k!r}; allowed: {', '.join(OBJECTIVES)}")
        ref = self.reference_values()
        p = np.array([weights.get(k, 0.0) / max(ref[k] ** (2 if k == "cg_straightness" else 1),
                                                1e-12) for k in OBJECTIVES])
        ubg = self.ubg_base.copy()
        for k, eps in (eps_constraints or {}).items():
            ubg[-3 + OBJECTIVES.index(k)] = eps**2 if k == "cg_straightness" else eps
        x0 = self._x0() if x0 is None else x0
        S = self._solver(tol, max_iter, print_level)
        t0 = time.perf_counter()
        with quiet_stdout():
            sol = S(x0=x0, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg_base, ubg=ubg)
        secs = time.perf_counter() - t0
        st = S.stats()
        status = st.get("return_status", "unknown")
        x = np.asarray(sol["x"]).ravel()
        res = self._result(x, float(sol["f"]), status, st, secs)
        res.design_gradient = self._sensitivity(np.asarray(sol["lam_x"]).ravel(), p, ref)
        return res

    def _sensitivity(self, lam_x: np.ndarray, p: np.ndarray, ref: dict) -> dict[str, float]:
        """d(objective)/dθ_k of the free parameters from the bound multipliers, in the units of
        the (single) weighted objective. Meaningful where a parameter's bounds are active, e.g.
        a design fixed by equal bounds: then it is the gradient of the optimal value."""
        L, nxn, n = self.layout, self.nxn, len(self.xs)
        tot = np.zeros(len(self.free))
        for i in range(n):
            tot += lam_x[i * nxn + L["d"].start: i * nxn + L["d"].stop]
        # ∇f + Jᵀλ_g + λ_x = 0 and the objective is Σ p_k·J_k: undo the weight and the scale.
        w = float(np.sum(p[p > 0])) if np.count_nonzero(p) == 1 else 1.0
        return {v.name: float(-tot[k] / w / self.scale[k]) for k, v in enumerate(self.free)}

    def _result(self, x: np.ndarray, cost: float, status: str, st: dict, secs: float
                ) -> DesignResult:
        L, nxn = self.layout, self.nxn
        d = x[L["d"]]  # node 0's copy (all equal at a solution)
        theta = np.asarray(self.theta_of(d)).ravel()
        names = self.model.rover.parameter_names
        E, T, C = (float(v) for v in self.nlp_funcs["obj"](x))
        tau = x[: len(self.xs) * nxn].reshape(len(self.xs), nxn)[:, L["tau"]]
        peak = float(np.abs(tau / self.model.counts).max())
        objs = {"energy": E, "peak_torque": peak, "cg_straightness": math.sqrt(max(C, 0.0))}
        success = status == "Solve_Succeeded"
        stats = {"iterations": int(st.get("iter_count", -1)), "solve_seconds": secs,
                 "build_seconds": self.build_seconds, "return_status": status,
                 "n_variables": self.N, "n_constraints": len(self.lbg_base)}
        return DesignResult(success, status, cost, {nm: float(theta[i])
                                                    for i, nm in enumerate(names)},
                            theta, objs, stats, self._binding(x, success), x)

    def node_values(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Per-node constraint values, physical-wheel torques and CG at a solution vector."""
        gv, tp, cgv = (np.asarray(v) for v in self.nlp_funcs["node"](x))
        return {"eq": gv[: self.n_eq], "ineq": gv[self.n_eq:], "tau_phys": tp, "cg": cgv}

    def _binding(self, x: np.ndarray, feasible: bool, top: int = 8) -> list[str]:
        """The most violated constraints (not feasible) or the active ones (optimal)."""
        v = self.node_values(x)
        g, eq = v["ineq"], np.abs(v["eq"])
        names = self.nodefun.ineq_names
        out = []
        if not feasible:
            viol = np.minimum(g, 0)
            for flat in np.argsort(viol, axis=None)[:top]:
                i, j = np.unravel_index(flat, g.shape)
                if viol[i, j] < -1e-6:
                    out.append(f"{names[i]} at x2={self.xs[j]:.3f} m violated by "
                               f"{-viol[i, j]:.3g}")
            eqn = self.nodefun.eq_names
            for flat in np.argsort(-eq, axis=None)[:3]:
                i, j = np.unravel_index(flat, eq.shape)
                if eq[i, j] > 1e-6:
                    out.append(f"{eqn[i]} residual {eq[i, j]:.3g} at x2={self.xs[j]:.3f} m")
            lo_hit = [f"{v.name} at a bound" for k, v in enumerate(self.free)
                      if min(abs(x[self.layout['d']][k] * self.scale[k] - v.lower),
                             abs(x[self.layout['d']][k] * self.scale[k] - v.upper)) < 1e-6]
            out += lo_hit
        else:
            seen: dict[str, list[float]] = {}
            for i, j in np.argwhere(g < 1e-5):
                seen.setdefault(names[i], []).append(float(self.xs[j]))
            for nm, xs in seen.items():
                out.append(f"{nm} active at {len(xs)} node(s), x2 in "
                           f"[{min(xs):.3f}, {max(xs):.3f}] m")
            for k, var in enumerate(self.free):
                val = x[self.layout["d"]][k] * self.scale[k]
                side = "lower" if abs(val - var.lower) < abs(val - var.upper) else "upper"
                if min(abs(val - var.lower), abs(val - var.upper)) < 1e-6 * max(1, abs(val)):
                    out.append(f"{var.name} at its {side} bound")
        return out
