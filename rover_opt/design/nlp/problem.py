"""The design NLP solved (docs/model.md §8): :class:`DesignProblem` is the transcription
(:mod:`.transcription`) with Ipopt (:mod:`.ipopt`) behind it, and :class:`DesignResult` what a
solve returns, with the constraints that bind and the design sensitivities
(:mod:`.diagnostics`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.util import quiet_stdout
from rover_opt.design.nlp import ipopt
from rover_opt.design.nlp.diagnostics import binding_constraints, design_sensitivity
from rover_opt.design.nlp.ipopt import Monitor
from rover_opt.design.nlp.soil_rows import wheel_geometry
from rover_opt.design.nlp.solution import DesignSolution
from rover_opt.design.nlp.transcription import OBJECTIVES, DesignTranscription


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
        energy (J), peak_torque (N·m per physical wheel), cg_straightness (m RMS),
        friction_required, traversal_time (s) at the nodes; battery_energy (J) and mass (kg)
        when the NLP carries them; on soil sinkage (m) and slip, the largest over wheels and
        nodes, and drawbar_margin (its epigraph: a lower bound of the least margin at the
        nodes, tight when it is maximized).
    stats : dict
        iterations, solve_seconds, build_seconds, return_status, problem size.
    binding : list of str
        The most violated constraints (unsuccessful run) or the active ones (optimal run).
    x : ndarray
        The raw solution vector (a warm start for another solve).
    solution : DesignSolution
        ``x`` parsed.
    design_gradient : dict
        ∂(objective)/∂θ_k of the free parameters from the bound multipliers.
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
    solution: DesignSolution | None = None
    design_gradient: dict[str, float] = field(default_factory=dict)


class DesignProblem(DesignTranscription):
    """The design NLP for one model, route and set of limits, solved by Ipopt: each set of
    options builds its solver once, and every solve reuses it (parameters as
    :class:`~.transcription.DesignTranscription`)."""

    def _solver(self, tol: float, max_iter: int, print_level: int, monitor: bool
                ) -> tuple[ca.Function, ipopt.IterationCallback | None]:
        """An Ipopt solver for these options, built once; with ``monitor``, its own iteration
        callback (which must live as long as the solver)."""
        key = (tol, max_iter, print_level, monitor)
        if key not in self._solvers:
            f = self.functions
            opts = {"jac_g": f["jac_g"], "hess_lag": f["hess_lag"], "print_time": False,
                    "ipopt.print_level": print_level, "ipopt.sb": "yes", "ipopt.tol": tol,
                    "ipopt.max_iter": max_iter, **ipopt.IPOPT_OPTIONS}
            if ipopt.SUPPLY_GRAD_F:
                opts["grad_f"] = f["grad_f"]
            cb = ipopt.IterationCallback(self.n_variables, self.rows.size) if monitor else None
            if cb is not None:
                opts["iteration_callback"] = cb
            with quiet_stdout():
                self._solvers[key] = (ca.nlpsol("design", "ipopt", self.nlp, opts), cb)
        return self._solvers[key]

    def solve(self, weights: dict[str, float], tol: float = 1e-6, max_iter: int = 500,
              eps_constraints: dict[str, float] | None = None,
              x0: np.ndarray | None = None, print_level: int = 0,
              monitor: Monitor | None = None) -> DesignResult:
        """Minimize Σ_k w_k·J_k/J_k(initial), optionally subject to J_k ≤ ε_k (Pareto sweeps).

        Parameters
        ----------
        weights : dict
            Objective name → weight (≥ 0).
        tol, max_iter : float, int
            Ipopt's tolerance and iteration limit.
        eps_constraints : dict, optional
            Objective name → upper bound (J, N·m or m).
        x0 : ndarray, optional
            Warm start from another solution's ``x`` (default: :meth:`x0`).
        monitor : callable, optional
            Called as ``monitor(iteration, objective, constraint_violation)`` each iteration.

        Returns
        -------
        DesignResult
            ``success`` only for Solve_Succeeded.

        Raises
        ------
        KeyboardInterrupt
            On Ctrl-C: Ipopt is stopped at its next iteration and no result is returned.
        """
        p, x0, lbx, ubx, lbg, ubg = self.setup(weights, eps_constraints, x0)
        S, callback = self._solver(tol, max_iter, print_level, monitor is not None)
        sol, status, stats = ipopt.run_ipopt(S, callback, monitor, x0, p, lbx, ubx, lbg, ubg)
        stats.update({"build_seconds": self.build_seconds, "n_variables": self.n_variables,
                      "n_constraints": self.rows.size,
                      "compiled_callbacks": self.compiled_callbacks})
        return self.result(np.asarray(sol["x"]).ravel(), float(sol["f"]), status, stats,
                           np.asarray(sol["lam_x"]).ravel(), p)

    def _soil_objectives(self, x: np.ndarray, sl: DesignSolution) -> dict[str, float]:
        """On soil, what the wheels do, not their epigraphs (one not asked for is fixed far
        off or left free): the soil's peak torque (not τ/n), the largest sinkage and slip,
        and the least drawbar-pull margin from the margin rows."""
        v = self.node_values(x)
        out = {"peak_torque": float(np.abs(v["tau_phys"]).max())}
        L, r = self.layout, wheel_geometry(self.model, sl.theta)[0]
        Xn = np.asarray(x[:-1]).reshape(len(self.xs), L.size)
        out["sinkage"] = float((2 * r * np.sin(Xn[:, L["th1"]] / 2) ** 2).max())
        out["slip"] = float(np.abs(Xn[:, L["slip"]]).max())
        if self.soil.margin:
            # Rows (N − n·floor − N_min)/w0 and (DP± − F ∓ M·W)/w0 give W = N/n and each
            # side's margin M + row·w0/W.
            names, g = self.nodes.ineq_names, v["ineq"]
            counts = self.model.counts
            w0 = self.nodes.weight / float(np.sum(counts))  # a wheel's share: the rows' unit
            M = Xn[:, L["soil_bounds"].start + 2]
            least = np.inf
            for j, w in enumerate(self.model.rover.wheel_names):
                N = g[names.index(f"normal force {w}")] * w0 + counts[j] * self.soil.load_floor \
                    + self.limits.N_min
                W = np.maximum(N / counts[j], 1e-12)
                for side in ("pull", "brake"):
                    row = g[names.index(f"drawbar margin {w} ({side})")]
                    least = min(least, float(np.min(M + row * w0 / W)))
            out["drawbar_margin"] = least
        return out

    def result(self, x: np.ndarray, cost: float, status: str, stats: dict[str, Any],
               lam_x: np.ndarray, p: np.ndarray) -> DesignResult:
        """A :class:`DesignResult` from Ipopt's solution ``x`` (and its bound multipliers)."""
        sl = self.parse(x)
        vals = [float(v) for v in self.functions["objectives"](x)]
        E, T, C, MU, Tt = vals[:5]
        objs = {"energy": E, "peak_torque": sl.peak_torque,
                "cg_straightness": math.sqrt(max(C, 0.0)), "friction_required": MU,
                "traversal_time": Tt}
        objs.update(zip(self.objective_names[5:], vals[5:], strict=True))
        if self.soil is not None:
            objs.update(self._soil_objectives(x, sl))
        success = status == "Solve_Succeeded"
        res = DesignResult(success, status, cost, sl.design, sl.theta, objs, stats,
                           binding_constraints(self, x, sl, success), x, sl)
        res.design_gradient = design_sensitivity(self, lam_x, p, objs["cg_straightness"])
        return res


__all__ = ["OBJECTIVES", "DesignProblem", "DesignResult"]
