"""The design NLP over the route, built once and solved many times by Ipopt
(docs/model.md §8).

Decision vector ``X = [x_0 … x_{n−1}, T_peak]``: one block per route node (layout in
:mod:`.node`) and the epigraph variable of the peak-torque objective. Every node carries its
own copy of the free design ``d`` and of the CG line's end points ``a``, ``b``, tied by linear
consensus rows, so the Hessian of the Lagrangian is block-diagonal over nodes: it and the
constraint Jacobian are assembled from one small symbolic per-node function evaluated with
``map`` (exact second derivatives at a fraction of the cost of differentiating the whole
graph).

Constraint rows, in the order of the registry (:mod:`.rows`): ``nodes`` (each node's
equalities and inequalities), ``consensus``, ``cg_line``, ``peak_torque``, ``continuity``
(Hermite steps between consecutive nodes: no branch jump, no dead point crossed between two
nodes), ``speed_profile`` (with a free profile: the trapezoid rows b_{i+1} − b_i =
½·(b′_i + b′_{i+1})·Δs that make the nodes' u² and d(u²)/ds one profile) and ``objectives``
(energy, T_peak, CG-straightness sum, the friction coefficient μ of the friction rows, the
traversal time: bounded only in ε-constraint sweeps, and the time also by a free profile's
mean speed or time). μ is fixed at the rover's value unless
``friction_required`` is weighted or ε-bounded: then it is free in [0, μ_rover] and minimizing
it minimizes the route-maximum friction the design needs (at the nodes).
"""

from __future__ import annotations

import logging
import time

import casadi as ca
import numpy as np

from rover_opt.core.compiled import CFLAGS_LARGE, compile_function
from rover_opt.design.checks import GeometricChecks
from rover_opt.design.limits import Limits
from rover_opt.design.nlp.bounds import variable_bounds
from rover_opt.design.nlp.hessian import lagrangian_hessian
from rover_opt.design.nlp.node import (
    EXTRAS,
    NodeLayout,
    NodeTranscription,
    build_node,
)
from rover_opt.design.nlp.rows import RowRegistry
from rover_opt.design.nlp.slope_rows import SideSlopeRows
from rover_opt.design.nlp.soil_rows import SoilGround, SoilStart, soil_start
from rover_opt.design.nlp.solution import DesignSolution, parse_solution
from rover_opt.design.nlp.space import DesignSpace, DesignVariable
from rover_opt.design.nlp.sparse import (
    INTERIOR_FRACTIONS,
    consensus_jacobian,
    interior_jacobian,
    interval_maxima,
    peak_jacobian,
    trapezoid_weights,
)
from rover_opt.design.nlp.stress_rows import near_sections
from rover_opt.design.nlp.warmstart import WarmStart
from rover_opt.design.nlp.weighting import ObjectiveWeighting
from rover_opt.design.speed import FreeSpeed
from rover_opt.rover.dynamics import RoverModel

log = logging.getLogger("rover_opt")

#: How the nodes carry the ground forces (:func:`.node.build_node`): ``multipliers`` (nc−1
#: closure multipliers per node) or ``rates`` (the (nc−1)·nw virtual-normal rates, the original
#: transcription: the same optimum, about twice the linear algebra).
FORMULATION = "multipliers"

#: Node-solves (nodes × a worker's solves) from which a sweep under ``solver.compile: auto``
#: compiles the NLP's per-node derivative functions: compiling CEDRA's takes ~8 s and saves
#: ~6 ms per node and solve (0.6 s of a 100-node energy solve, benchmarks/bench_nlp.py).
COMPILE_PAYS = 1200


#: Every objective a study may weight or bound; the :data:`~.node.EXTRAS` (battery_energy,
#: mass) are in an NLP's rows only when it was built with them
#: (:attr:`DesignTranscription.objective_names`).
BASE_OBJECTIVES = ("energy", "peak_torque", "cg_straightness", "friction_required",
                   "traversal_time")
OBJECTIVES = BASE_OBJECTIVES + EXTRAS


class DesignTranscription(ObjectiveWeighting):
    """The design NLP for one model, route and set of limits, transcribed: its unknowns,
    rows, bounds and exact derivatives (:class:`~.problem.DesignProblem` solves it).

    Parameters
    ----------
    model : RoverModel
    variables : list of DesignVariable
        Parameters the study names; those not listed keep the model's values.
    xs : ndarray
        Reference wheel contact abscissas of the nodes, m.
    speed : float
        Drive speed, m/s; with a free ``profile`` the constant speed the solve starts from.
    limits : Limits
        The limits imposed at the nodes (a study passes backed-off ones).
    profile : FreeSpeed, optional
        A free speed profile: u² and d(u²)/ds become unknowns of every node (docs/model.md
        §8.7), within the profile's speed and acceleration bounds and for its traversal time.
    compiled : bool or 'auto'
        Run the per-node Jacobian, gradient and Hessian behind Ipopt's callbacks as compiled C
        (:mod:`rover_opt.core.compiled`; the same numbers to rounding). ``'auto'``: when their
        libraries are already cached (a sweep decides for its workers with
        :data:`COMPILE_PAYS`).
    extras : tuple of str
        Objective rows beyond the base five, from :data:`~.node.EXTRAS`: the battery's energy
        (docs/model.md §17.5) and the rover's mass, so that they can be weighted or bounded
        (the mass by ``limits.max_mass``); without them the NLP is exactly as it was before
        they existed.
    stress : {'near', 'all'}
        Stress rows for the sections near their limit at the start, or for all.
    soil : SoilGround, optional
        Soft soil under the whole route (docs/model.md §18.4): each node carries its wheels'
        slips and entry angles, the energy takes the soil's losses, and the objectives gain
        ``sinkage``, ``slip`` and (with ``soil.margin``) ``drawbar_margin``.

    Attributes
    ----------
    space : DesignSpace
    warm : WarmStart
        The initial design through the simulator: the default starting point.
    checks : GeometricChecks
        The geometric checks (with the reference branch); the verifier uses the same.
    rows : RowRegistry
    """

    def __init__(self, model: RoverModel, variables: list[DesignVariable], xs: np.ndarray,
                 speed: float, limits: Limits, profile: FreeSpeed | None = None,
                 compiled: bool | str = "auto", extras: tuple[str, ...] = (),
                 stress: str = "near", soil: SoilGround | None = None):
        t0 = time.perf_counter()
        if not (isinstance(compiled, bool) or compiled == "auto"):
            raise ValueError(f"compiled must be True, False or 'auto', not {compiled!r}")
        self._compile = compiled if compiled != "auto" else None
        self.model, self.xs, self.limits = model, np.asarray(xs, float), limits
        self.profile = profile
        if limits.max_mass is not None and "mass" not in extras:
            extras = (*extras, "mass")
        unknown = [k for k in extras if k not in EXTRAS]
        if unknown:
            raise ValueError(f"unknown extra objective {unknown[0]!r}; allowed: "
                             f"{', '.join(EXTRAS)}")
        self.extras = tuple(k for k in EXTRAS if k in extras)  # one order
        if soil is not None and (self.extras and self.extras != ("mass",)
                                 or limits.safety_factor is not None):
            raise ValueError("on soft soil the battery's energy and the stress rows are not "
                             "built (they take the rigid wheel's torques)")
        self.soil = soil
        self.objective_names = BASE_OBJECTIVES + self.extras + (soil.objectives if soil
                                                                else ())
        self.space = DesignSpace(model, variables)
        # The route's length as the NLP integrates it (trapezoid of ρ over the nodes): a
        # constant speed U then takes exactly length/U, so `mean: U` admits it.
        self.route_length = self._route_length()
        self.target_time = profile.target_time(self.route_length) if profile else None
        if profile is not None:
            speed = profile.start_speed(self.route_length, speed)
        self.speed = speed
        self.warm = WarmStart.from_simulator(model, self.space.theta_init, self.xs, speed,
                                             limits)
        self.checks = GeometricChecks(model, self.warm.pose)
        free = profile is not None
        braking = "battery_energy" in self.extras and model.rover.battery.regen_efficiency < 1
        self.stress_sections = self._stressed_sections(stress)
        self.soil_start: SoilStart | None = None
        if soil is not None:
            self.soil_start = soil_start(model, soil, self.warm.C, self.space.theta_init, speed,
                                         limits.torques, limits.N_min)
        self.slope = (SideSlopeRows(model, limits.side_slope_deg)
                      if limits.side_slope_deg is not None else None)
        self.nodes = build_node(model, limits, None if free else speed, self.checks,
                                profile.accel if free else None, FORMULATION, braking,
                                self.stress_sections, soil, self.slope)
        self.layout = NodeLayout.build(model.nc, model.nw, self.space.n_free, free,
                                       FORMULATION, self.nodes.n_pin_forces, braking, soil,
                                       self.slope.n if self.slope else 0)
        self.node = NodeTranscription(model, self.space, self.nodes, self.layout,
                                      None if free else speed, len(self.xs), self.extras)
        self._build()
        self._solvers: dict[tuple, ca.Function] = {}
        self.build_seconds = time.perf_counter() - t0

    def _stressed_sections(self, which: str) -> tuple[int, ...] | None:
        """The sections that get stress rows (:func:`.node.near_sections`)."""
        m, lim = self.model, self.limits
        if lim.safety_factor is None or m.rover.structure is None or which == "all":
            return None
        if which != "near":
            raise ValueError(f"stress must be 'all' or 'near', not {which!r}")
        return near_sections(m, self.warm, self.space.theta_init, self.speed, lim,
                             {v.name for v in self.space.free})

    # ---- conveniences ----------------------------------------------------------------------
    @property
    def free(self) -> list[DesignVariable]:
        return self.space.free

    @property
    def n_variables(self) -> int:
        return len(self.lbx)

    def x0(self) -> np.ndarray:
        """The default starting point: the initial design as the simulator runs it (built
        once; a copy each call)."""
        if not hasattr(self, "_x0"):
            st, L = self.soil_start, self.layout
            self._x0 = self.warm.vector(self.model, self.space, self.layout, self.speed,
                                        self.nodes.multipliers,
                                        tau=None if st is None else st.tau)
            if st is not None:  # §18.2's controller at every node
                X = self._x0[:-1].reshape(len(self.xs), L.size)
                X[:, L["slip"]], X[:, L["th1"]], X[:, L["th1m"]] = st.slip, st.th1, st.th1m
                X[:, L["soil_bounds"]] = [st.max_sinkage, st.max_slip,
                                          st.min_margin][:self.soil.n_bounds]
                self._x0[-1] = np.abs(st.torque).max()
            if self.slope is not None:  # ΔN by least squares at the start's loads
                X = self._x0[:-1].reshape(len(self.xs), L.size)
                N = np.array([r.N for r in self.warm.traction])
                X[:, L["dN"]] = self.slope.start(self.warm.C, self.space.theta_init, N,
                                                 self.nodes.weight)
        return self._x0.copy()

    def parse(self, x: np.ndarray) -> DesignSolution:
        """The solution vector as a :class:`DesignSolution`."""
        return parse_solution(x, self.model, self.space, self.layout, self.xs, self.speed)

    def slot_entries(self, name: str, k: int | None = None) -> np.ndarray:
        """Indices of every node's copy of a slot of the node block (its ``k``-th entry
        only, given ``k``)."""
        L = self.layout
        cols = np.arange(L[name].start, L[name].stop) if k is None else [L[name].start + k]
        return (np.arange(len(self.xs))[:, None] * L.size + np.asarray(cols)[None, :]).ravel()

    def consensus_rows(self, name: str, k: int = 0) -> np.ndarray:
        """The consensus rows (within their block) of entry ``k`` of a copied slot."""
        L = self.layout
        zr = list(range(L["d"].start, L["mu"].stop))
        return np.arange(len(self.xs) - 1) * len(zr) + zr.index(L[name].start + k)

    def quadrature(self) -> np.ndarray:
        """Trapezoidal weights of the nodes along s (m)."""
        return trapezoid_weights(self.xs)

    def _g_s(self, xs: np.ndarray) -> np.ndarray:
        """ds/dσ at abscissas ``xs`` for the initial design."""
        return self.model.kin.path_g_s(xs, self.space.theta_init)

    def _route_length(self) -> float:
        """Σ_i w_i·ρ(s_i): the reference wheel-centre path's length over the nodes, m."""
        return float(np.dot(self.quadrature(), 1.0 / self._g_s(self.xs)))

    def _g_bound(self) -> np.ndarray:
        """Per node, the largest ds/dσ on its two intervals (ones at constant speed)."""
        if self.profile is None:
            return np.ones(len(self.xs))
        return interval_maxima(self.xs, self._g_s)

    # ---- transcription ---------------------------------------------------------------------
    def _build(self) -> None:
        m, n, L = self.model, len(self.xs), self.layout
        nw, nc = m.nw, m.nc
        nxn, ng, k = L.size, self.node.ng, nc - 1
        N = n * nxn + 1
        X = ca.MX.sym("X", N)
        Xn = ca.reshape(X[: n * nxn], nxn, n)
        T = X[-1]
        ds = np.diff(self.xs)
        wts = self.quadrature()
        S_, W_ = ca.DM(self.xs).T, ca.DM(wts).T
        self._g_hat = ca.DM(self._g_bound()).T
        kern = self._kernels()
        v = self.node.val.map(n)(x=Xn, s=S_, w=W_, g=self._g_hat)
        jb = kern["jac"].map(n)(x=Xn, s=S_, w=W_, g=self._g_hat)
        rows = self.rows = RowRegistry()
        ref = m.kin.position_name
        names = self.nodes.eq_names + self.nodes.ineq_names
        xs = self.xs

        # Each node's equalities (= 0) and inequalities (≥ 0).
        J_node = ca.horzcat(ca.diagcat(*ca.horzsplit(jb["gn"], nxn)), ca.MX(n * ng, 1))
        n_eq = self.node.n_eq
        rows.add("nodes", ca.vec(v["gn"]), J_node,
                 np.tile(np.zeros(ng), n),
                 np.tile(np.r_[np.zeros(n_eq), np.full(ng - n_eq, np.inf)], n),
                 lambda r: f"{names[r % ng]} at {ref}={xs[r // ng]:.3f} m")
        # Consensus: every node's copy of d, a, b, the soil's bounds and μ equals the next
        # one's (a fixed copy's rows are switched off in setup(): ObjectiveWeighting).
        zr = list(range(L["d"].start, L["mu"].stop))
        rows.add("consensus", ca.vec(Xn[zr, 1:] - Xn[zr, :-1]),
                 consensus_jacobian(n, nxn, zr), 0.0, 0.0,
                 lambda r: f"design copy {r % len(zr)} between nodes {r // len(zr)} and "
                           f"{r // len(zr) + 1}")
        # The CG line's ends: a at the first node's CG, b at the last's.
        eb = ca.horzsplit(jb["e"], nxn)
        zero = ca.MX(2, nxn)
        rows.add("cg_line", ca.vertcat(v["e"][0:2, 0], v["e"][2:4, n - 1]),
                 ca.vertcat(ca.horzcat(eb[0][0:2, :], *([zero] * (n - 1)), ca.MX(2, 1)),
                            ca.horzcat(*([zero] * (n - 1)), eb[n - 1][2:4, :], ca.MX(2, 1))),
                 0.0, 0.0, lambda r: ("CG line start", "CG line end")[r // 2])
        # Peak-torque epigraph: ±τ_j/n_j − T ≤ 0.
        tpv = ca.vec(v["tau_phys"])
        wn = m.rover.wheel_names
        if self.node.soil:  # the soil's torques: each node's own Jacobian of them
            P = ca.diagcat(*ca.horzsplit(jb["P"], nxn))
            one = ca.DM.ones(n * nw, 1)
            J_peak = ca.vertcat(ca.horzcat(P, -one), ca.horzcat(-P, -one))
        else:
            J_peak = peak_jacobian(m.counts, n, nxn, L["tau"].start)
        rows.add("peak_torque", ca.vertcat(tpv - T, -tpv - T), J_peak, -np.inf, 0.0,
                 lambda r: f"peak torque {wn[r % nw]} at {ref}={xs[(r % (nw * n)) // nw]:.3f} m")
        # Hermite (cubic) step between nodes: a jump to another assembly branch, or a path
        # through a dead point between two nodes, cannot satisfy it.
        D1, D2 = ca.DM(ds).T, ca.DM(ds**2 / 12).T
        cpn = Xn[L["cp"], :]
        g_cont = ca.vec(cpn[:, 1:] - cpn[:, :-1]
                        - 0.5 * (v["q"][:, :-1] + v["q"][:, 1:]) * ca.repmat(D1, k, 1)
                        - (v["h"][:, :-1] - v["h"][:, 1:]) * ca.repmat(D2, k, 1))
        Icp = ca.DM.zeros(k, nxn)
        for r_ in range(k):
            Icp[r_, L["cp"].start + r_] = 1.0
        qb, hb = ca.horzsplit(jb["q"], nxn), ca.horzsplit(jb["h"], nxn)
        left = [-Icp - 0.5 * ds[i] * qb[i] - ds[i] ** 2 / 12 * hb[i] for i in range(n - 1)]
        right = [Icp - 0.5 * ds[i] * qb[i + 1] + ds[i] ** 2 / 12 * hb[i + 1]
                 for i in range(n - 1)]
        J_cont = (ca.horzcat(ca.diagcat(*left), ca.MX(k * (n - 1), nxn + 1))
                  + ca.horzcat(ca.MX(k * (n - 1), nxn), ca.diagcat(*right), ca.MX(k * (n - 1), 1)))
        # Its tolerance per interval: the coarser the nodes, the larger the Hermite defect of
        # even the initial (truly continuous) path; a branch jump is O(1) rad.
        c0 = np.asarray(ca.Function("continuity", [X], [g_cont])(self.x0())).ravel()
        tol_c = np.maximum(self.limits.continuity, 2 * np.abs(c0))
        coords = [nm for i, nm in enumerate(m.rover.coordinate_names) if i != m.kin.ref]
        rows.add("continuity", g_cont, J_cont, -tol_c, tol_c,
                 lambda r: f"continuity of {coords[r % k]} between {ref}={xs[r // k]:.3f} and "
                           f"{xs[r // k + 1]:.3f} m")
        if L.free_speed:
            # One profile through the nodes: trapezoid steps of b = u² with slopes b′ = db/ds.
            b_, bp_ = Xn[L["u2"].start, :], Xn[L["du2"].start, :]
            g_sp = (b_[1:] - b_[:-1] - 0.5 * (bp_[:-1] + bp_[1:]) * ca.DM(ds).T).T
            r_, c_, v_ = [], [], []
            for i in range(n - 1):
                for col, val in ((i * nxn + L["u2"].start, -1.0),
                                 ((i + 1) * nxn + L["u2"].start, 1.0),
                                 (i * nxn + L["du2"].start, -0.5 * ds[i]),
                                 ((i + 1) * nxn + L["du2"].start, -0.5 * ds[i])):
                    r_.append(i)
                    c_.append(col)
                    v_.append(val)
            rows.add("speed_profile", g_sp, ca.DM.triplet(r_, c_, ca.DM(v_), n - 1, N), 0.0,
                     0.0, lambda r: f"speed profile between {ref}={xs[r]:.3f} and "
                                    f"{xs[r + 1]:.3f} m")
            # u² between nodes (quadratic there, linear in the node unknowns): its bounds at a
            # quarter, half and three quarters of every interval, where a slope that changes
            # sign would otherwise dip below the least speed unseen.
            J_in = interior_jacobian(self.xs, L, n, nxn, N)
            fr = INTERIOR_FRACTIONS
            rows.add("speed_between", ca.mtimes(J_in, X), J_in, self.profile.min**2,
                     self.profile.max**2,
                     lambda r: f"speed at {ref}="
                               f"{xs[r // len(fr)] + fr[r % len(fr)] * ds[r // len(fr)]:.3f} m")
        # The objectives as rows: bounded only by ε-constraints (and the time by a profile).
        Etot, Ctot, Ttot = ca.sum2(v["E"]), ca.sum2(v["C"]), ca.sum2(v["T"])
        J_T = ca.DM.triplet([0], [N - 1], ca.DM([1.0]), 1, N)
        i_mu = L["mu"].start  # node 0's copy (all are equal by consensus)
        MU = X[i_mu]
        J_mu = ca.DM.triplet([0], [i_mu], ca.DM([1.0]), 1, N)
        objs = [Etot, T, Ctot, MU, Ttot]
        J_obj = [ca.horzcat(ca.vec(jb["E"]).T, ca.MX(1, 1)), J_T,
                 ca.horzcat(ca.vec(jb["C"]).T, ca.MX(1, 1)), J_mu,
                 ca.horzcat(ca.vec(jb["T"]).T, ca.MX(1, 1))]
        nx = len(self.extras)
        end_grads = None  # (row of the battery, dB at the first node, dB at the last)
        if nx:
            xo = ca.vertsplit(ca.sum2(v["X"]))
            JX = ca.horzcat(jb["X"], ca.MX(nx, 1))  # node i's block in its columns
            if self.node.ends is not None:
                # The motors' work: the mechanical energy's change between the route's ends.
                ib = self.extras.index("battery_energy")
                b0 = self.node.ends(x=Xn[:, 0], s=float(xs[0]))
                b1 = self.node.ends(x=Xn[:, n - 1], s=float(xs[-1]))
                xo[ib] = xo[ib] + b1["B"] - b0["B"]
                row = ca.horzcat(-b0["dB"].T, ca.MX(1, (n - 2) * nxn), b1["dB"].T, ca.MX(1, 1))
                sel = ca.DM.zeros(nx, 1)
                sel[ib] = 1.0
                JX = JX + ca.mtimes(sel, row)
                end_grads = (ib, b0["dB"], b1["dB"])
            objs += xo
            J_obj.append(JX)
        i_soil = []  # node 0's copies of the soil's bounds (Z, S, M): linear objectives
        if self.soil is not None:
            i_soil = [L["soil_bounds"].start + k for k in range(self.soil.n_bounds)]
            objs += [X[i] for i in i_soil]
            J_obj += [ca.DM.triplet([0], [i], ca.DM([1.0]), 1, N) for i in i_soil]
        onames = self.objective_names
        rows.add("objectives", ca.vertcat(*objs), ca.vertcat(*J_obj), -np.inf, np.inf,
                 lambda r: onames[r])

        g, J = rows.g, rows.jacobian
        p = ca.MX.sym("p", len(onames))  # weights, already divided by reference values
        f = sum((p[i] * o for i, o in enumerate(objs)), ca.MX(0))
        jac_g = ca.Function("jac_g", [X, p], [g, J], ["x", "p"], ["g", "jac_g_x"])
        # ∇f from the nodes' objective gradients (f is linear in the objective rows).
        gb = kern["grad"].map(n)(x=Xn, s=S_, w=W_, g=self._g_hat)
        gsum = p[0] * gb["E"] + p[2] * gb["C"] + p[4] * gb["T"]
        if nx:  # gb["X"]: (nxn, nx·n), node i's gradients in columns i·nx … i·nx + nx − 1
            gsum = gsum + ca.horzcat(*[ca.mtimes(blk, p[5:5 + nx])
                                       for blk in ca.horzsplit(gb["X"], nx)])
        if end_grads is not None:
            ib, d0, d1 = end_grads
            gsum = ca.horzcat(gsum[:, 0] - p[5 + ib] * d0, gsum[:, 1:n - 1],
                              gsum[:, n - 1] + p[5 + ib] * d1)
        gf = ca.vec(gsum)
        e_T = ca.DM.triplet([N - 1], [0], ca.DM([1.0]), N, 1)
        e_mu = ca.DM.triplet([i_mu], [0], ca.DM([1.0]), N, 1)
        gfx = ca.vertcat(gf, ca.MX(1, 1)) + p[1] * e_T + p[3] * e_mu
        for pos, i in enumerate(i_soil):  # not k: the continuity rows' labels read it
            gfx = gfx + p[5 + nx + pos] * ca.DM.triplet([i], [0], ca.DM([1.0]), N, 1)
        grad_f = ca.Function("grad_f", [X, p], [f, gfx], ["x", "p"], ["f", "grad_f_x"])
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", rows.size)
        hess = ca.Function("hess_lag", [X, p, lam_f, lam_g],
                           [lagrangian_hessian(self, Xn, p, lam_f, lam_g, W_, ds, kern["hess"])],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        self.functions = {"g": ca.Function("g", [X], [g]),
                          "objectives": ca.Function("objectives", [X], objs),
                          "nodes": ca.Function("node_values", [X], [v["gn"], v["tau_phys"],
                                                                    v["cg"]]),
                          "f": ca.Function("f", [X, p], [f]), "jac_g": jac_g, "hess_lag": hess,
                          "grad_f": grad_f}
        self.nlp = {"x": X, "p": p, "f": f, "g": g}
        self._bounds(N)

    def _kernels(self) -> dict[str, ca.Function]:
        """The node's Jacobian, gradient and Hessian functions, compiled or not (``compiled``
        of the constructor); ``self.compiled_callbacks`` says which."""
        base = {k: getattr(self.node, k) for k in ("jac", "grad", "hess")}
        if self._compile is False:
            self.compiled_callbacks = False
            return base
        build = self._compile is True
        tag = f"nlp_{self.model.rover.name}"
        out = {k: compile_function(f, f"{tag}_{k}", CFLAGS_LARGE, build=build)
               for k, f in base.items()}
        if not build and any(out[k] is base[k] for k in base):
            out = base  # not all cached: a partly compiled set gains little
        self.compiled_callbacks = all(out[k] is not base[k] for k in base)
        return out

    def _bounds(self, N: int) -> None:
        self.lbx, self.ubx = variable_bounds(self, N)

    def node_values(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Per-node rows (eq (n_eq, n), ineq (n_in, n)), physical-wheel torques and CG."""
        gv, tp, cgv = (np.asarray(v) for v in self.functions["nodes"](x))
        n_eq = self.node.n_eq
        return {"eq": gv[:n_eq], "ineq": gv[n_eq:], "tau_phys": tp, "cg": cgv}
