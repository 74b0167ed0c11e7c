"""One design over several routes at once: a course of terrains and conditions
(docs/model.md §11).

Each scenario is a :class:`~.problem.DesignProblem` of its own (its model, route, limits and
normalization); the course NLP stacks them with one shared design:

    X = [X_1, …, X_S, t, z_1, …, z_S],   g = [g_1, …, g_S, link, epigraph],
    link:  d_s(node 0) − d_1(node 0) = 0 for s ≥ 2 (the design is shared),
    sum:   f = Σ_s w_s·f_s(X_s)
    worst: f = t,  w_s·f_s(X_s) − t ≤ 0  (an epigraph, not a non-smooth max)
    mean:  f = Σ_s π_s·f_s(X_s),  π_s = w_s/Σw  (the sample average)
    cvar:  f = t + (1/α)·Σ_s π_s·z_s,  f_s(X_s) − t − z_s ≤ 0,  z_s ≥ 0
           (Rockafellar–Uryasev: at the optimum t is the α-VaR and f the mean of the worst
           α fraction of the f_s)

(z only for cvar). For sum and worst f_s is scenario s's weighted objective normalized by its
own initial design; for mean and cvar by the mean over scenarios of the initial values, so
that f is the sample mean (or CVaR) of the objective itself, relative to the initial design's
mean. The Jacobian and the Hessian of the Lagrangian are block-diagonal over scenarios (plus
the linear link and epigraph rows) and reuse each scenario's exact derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.util import quiet_stdout
from rover_opt.design.nlp.ipopt import IPOPT_OPTIONS, IterationCallback, Monitor, run_ipopt
from rover_opt.design.nlp.problem import DesignProblem, DesignResult

AGGREGATES = ("sum", "worst", "mean", "cvar")


@dataclass
class CourseResult:
    """Outcome of :meth:`CourseProblem.solve`: the shared design and one
    :class:`~.problem.DesignResult` per scenario (same solve, same status)."""

    success: bool
    status: str
    cost: float
    design: dict[str, float]
    results: dict[str, DesignResult]
    stats: dict[str, Any]
    scenario_costs: dict[str, float] = field(default_factory=dict)


class CourseProblem:
    """The course NLP over named scenarios.

    Parameters
    ----------
    problems : dict
        Scenario name → DesignProblem, all with the same free parameters (in order).
    weights : dict
        Scenario name → weight (≥ 0).
    aggregate : {'sum', 'worst', 'mean', 'cvar'}
    alpha : float, optional
        The tail fraction of ``cvar`` (0 < α ≤ 1).
    """

    def __init__(self, problems: dict[str, DesignProblem], weights: dict[str, float],
                 aggregate: str = "sum", alpha: float | None = None):
        if aggregate not in AGGREGATES:
            raise ValueError(f"aggregate must be one of {AGGREGATES}, got {aggregate!r}")
        if (aggregate == "cvar") != (alpha is not None) or (alpha is not None
                                                            and not 0 < alpha <= 1):
            raise ValueError(f"cvar needs 0 < alpha <= 1 (and only cvar takes one), got {alpha}")
        self.problems, self.weights, self.aggregate = problems, weights, aggregate
        self.alpha = alpha
        self.names = list(problems)
        first = problems[self.names[0]]
        free = [v.name for v in first.free]
        for nm, pr in problems.items():
            if [v.name for v in pr.free] != free:
                raise ValueError(f"scenario {nm} has other free parameters than {self.names[0]}")
        self.n_free = len(free)
        self.sizes = [pr.n_variables for pr in problems.values()]
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self._build()
        self._solvers: dict[tuple, Any] = {}

    def _build(self) -> None:
        S = len(self.names)
        cvar = self.aggregate == "cvar"
        self.t_index = int(self.offsets[-1])
        N = self.t_index + 1 + (S if cvar else 0)
        X = ca.MX.sym("X", N)
        t = X[self.t_index]
        z = X[self.t_index + 1:] if cvar else None
        ps = [ca.MX.sym(f"p_{i}", len(self.problems[nm].objective_names))
              for i, nm in enumerate(self.names)]
        P = ca.vertcat(*ps)
        gs, Js, fs, gradf = [], [], [], []
        for i, nm in enumerate(self.names):
            pr = self.problems[nm]
            xi = X[self.offsets[i]:self.offsets[i + 1]]
            out = pr.functions["jac_g"](x=xi, p=ps[i])
            gs.append(out["g"])
            Js.append(out["jac_g_x"])
            fs.append(pr.functions["f"](xi, ps[i]))
            # f_s is linear in its objective rows: ∇f_s = p_sᵀ·J_s[objectives] (with the
            # CG rows as they are: the NLP minimizes the mean square).
            obj = pr.rows["objectives"]
            gradf.append(ca.mtimes(ps[i].T, out["jac_g_x"][obj.start:obj.stop, :]))
        J_blocks = ca.diagcat(*Js)
        J = ca.horzcat(J_blocks, ca.MX(J_blocks.shape[0], N - self.t_index))
        g = ca.vertcat(*gs)
        # The shared design: node 0's copy of d in every scenario equals scenario 1's.
        link_r, link_c, link_v = [], [], []
        L0 = self.problems[self.names[0]].layout
        for i in range(1, S):
            Li = self.problems[self.names[i]].layout
            for k in range(self.n_free):
                r = (i - 1) * self.n_free + k
                link_r += [r, r]
                link_c += [self.offsets[i] + Li["d"].start + k, L0["d"].start + k]
                link_v += [1.0, -1.0]
        n_link = (S - 1) * self.n_free
        J_link = ca.DM.triplet(link_r, link_c, ca.DM(link_v), n_link, N)
        g_link = ca.mtimes(J_link, X)
        w = [float(self.weights[nm]) for nm in self.names]
        pi = [wi / sum(w) for wi in w]
        worst = self.aggregate == "worst"
        epi = worst or cvar
        rows_w = []
        J_w = []
        n_extra = N - self.t_index  # t (and z)
        for i in range(S):
            if epi:
                c = w[i] if worst else 1.0
                rows_w.append(c * fs[i] - t - (z[i] if cvar else 0))
                blk = [ca.MX(1, self.sizes[j]) for j in range(S)]
                blk[i] = c * gradf[i]
                tail = np.zeros((1, n_extra))
                tail[0, 0] = -1.0
                if cvar:
                    tail[0, 1 + i] = -1.0
                J_w.append(ca.horzcat(*blk, ca.DM(tail)))
        self.n_base = g.shape[0]
        self.n_link = n_link
        g_all = ca.vertcat(g, g_link, *rows_w)
        J_all = ca.vertcat(J, J_link, *J_w)
        if worst:
            f = t
        elif cvar:
            f = t + sum(pi[i] * z[i] for i in range(S)) / self.alpha
        else:
            f = sum((pi[i] if self.aggregate == "mean" else w[i]) * fs[i] for i in range(S))
        self.n_g = g_all.shape[0]
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        H = []
        r0 = 0
        for i, nm in enumerate(self.names):
            pr = self.problems[nm]
            ng_i = pr.rows.size
            # f_s enters the objective (sum, mean) or its epigraph row (worst, cvar) linearly.
            lf = lam_g[self.n_base + n_link + i] * (w[i] if worst else 1.0) if epi else \
                lam_f * (pi[i] if self.aggregate == "mean" else w[i])
            H.append(pr.functions["hess_lag"](x=X[self.offsets[i]:self.offsets[i + 1]], p=ps[i],
                                              lam_f=lf, lam_g=lam_g[r0:r0 + ng_i])
                     ["hess_gamma_x_x"])
            r0 += ng_i
        hess = ca.diagcat(*H, ca.MX(N - self.t_index, N - self.t_index))
        self.functions = {
            "jac_g": ca.Function("jac_g", [X, P], [g_all, J_all], ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function("hess_lag", [X, P, lam_f, lam_g], [hess],
                                    ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]),
            "costs": ca.Function("costs", [X, P], [ca.vertcat(*fs)]),
        }
        self.nlp = {"x": X, "p": P, "f": f, "g": g_all}
        self.N = N

    def _common_normalization(self, parts: list[tuple]) -> list[tuple]:
        """``parts`` with every scenario's weights vector over the mean of the scenarios'
        initial values instead of its own (mean and cvar: f_s is then the objective itself,
        relative to the initial design's mean, and comparable across scenarios)."""
        scales = [self.problems[nm].objective_scales() for nm in self.names]
        if len({len(sc) for sc in scales}) != 1:  # refused by the study (soft and rigid)
            raise ValueError("mean and cvar need the same objectives on every scenario")
        common = np.mean(scales, axis=0)
        return [(q[0] * sc / common, *q[1:]) for q, sc in zip(parts, scales, strict=True)]

    @property
    def n_variables(self) -> int:
        return self.N

    def _solver(self, tol: float, max_iter: int, monitor: bool) -> tuple[Any, Any]:
        key = (tol, max_iter, monitor)
        if key not in self._solvers:
            f = self.functions
            opts = {"jac_g": f["jac_g"], "hess_lag": f["hess_lag"], "print_time": False,
                    "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": tol,
                    "ipopt.max_iter": max_iter, **IPOPT_OPTIONS}
            cb = IterationCallback(self.N, self.n_g) if monitor else None
            if cb is not None:
                opts["iteration_callback"] = cb
            with quiet_stdout():
                self._solvers[key] = (ca.nlpsol("course", "ipopt", self.nlp, opts), cb)
        return self._solvers[key]

    def solve(self, weights: dict[str, float], tol: float = 1e-6, max_iter: int = 500,
              monitor: Monitor | None = None) -> CourseResult:
        """Minimize the aggregate of the scenarios' weighted objectives with one design.

        Returns
        -------
        CourseResult
            ``success`` only for Solve_Succeeded.
        """
        # Each scenario takes the objectives it has: a soil objective only the soft ones.
        parts = [self.problems[nm].setup({k: v for k, v in weights.items()
                                          if k in self.problems[nm].objective_names})
                 for nm in self.names]
        if self.aggregate in ("mean", "cvar"):
            parts = self._common_normalization(parts)
        p = np.concatenate([q[0] for q in parts])
        x0 = np.concatenate([q[1] for q in parts])
        S_ = len(self.names)
        costs0 = np.asarray(self.functions["costs"](
            np.concatenate([x0, np.zeros(self.N - len(x0))]), p)).ravel()
        w = np.array([self.weights[nm] for nm in self.names])
        cvar = self.aggregate == "cvar"
        if cvar:
            # t starts at the initial design's α-VaR (unweighted: a start value only), each
            # z_s at its excess over it.
            t0_ = float(np.quantile(costs0, 1 - self.alpha))
            extra0 = np.r_[t0_, np.maximum(costs0 - t0_, 0.0)]
            lbx_e, ubx_e = np.r_[-np.inf, np.zeros(S_)], np.full(S_ + 1, np.inf)
        else:
            # The epigraph starts at the worst scenario's cost (every scenario's cost is 1 at
            # the initial design, times its weight).
            extra0 = np.array([float(np.max(w * costs0))])
            lbx_e, ubx_e = np.array([-np.inf]), np.array([np.inf])
        x0 = np.concatenate([x0, extra0])
        lbx = np.concatenate([*[q[2] for q in parts], lbx_e])
        ubx = np.concatenate([*[q[3] for q in parts], ubx_e])
        n_w = S_ if self.aggregate in ("worst", "cvar") else 0
        lbg = np.concatenate([q[4] for q in parts] + [np.zeros(self.n_link), np.full(n_w, -np.inf)])
        ubg = np.concatenate([q[5] for q in parts] + [np.zeros(self.n_link), np.zeros(n_w)])
        S, cb = self._solver(tol, max_iter, monitor is not None)
        sol, status, stats = run_ipopt(S, cb, monitor, x0, p, lbx, ubx, lbg, ubg)
        x = np.asarray(sol["x"]).ravel()
        lam_x = np.asarray(sol["lam_x"]).ravel()
        stats.update({"build_seconds": sum(pr.build_seconds for pr in self.problems.values()),
                      "n_variables": self.N, "n_constraints": self.n_g,
                      "compiled_callbacks": all(pr.compiled_callbacks
                                                for pr in self.problems.values())})
        results: dict[str, DesignResult] = {}
        costs = np.asarray(self.functions["costs"](x, p)).ravel()
        k0 = 0
        for i, nm in enumerate(self.names):
            sl = slice(self.offsets[i], self.offsets[i + 1])
            k = len(self.problems[nm].objective_names)
            results[nm] = self.problems[nm].result(x[sl], float(costs[i]), status, stats,
                                                   lam_x[sl], p[k0:k0 + k])
            k0 += k
        first = results[self.names[0]]
        return CourseResult(status == "Solve_Succeeded", status, float(sol["f"]), first.design,
                            results, stats, {nm: float(costs[i]) for i, nm in
                                             enumerate(self.names)})


__all__ = ["AGGREGATES", "CourseProblem", "CourseResult"]
