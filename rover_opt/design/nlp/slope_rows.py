"""The side slope with the suspension free as node rows of the design NLP (docs/model.md
§19.1): per node the lateral load shift ΔN of each wheel pair (unknowns, in units of the
rover's weight) that does no work in the sided links' motions and balances the roll moment
of gravity tilted sideways by the limit α0, and rows keeping every wheel of a pair loaded:
N_j/2 ± ΔN_j ≥ 0. The condition is the LP of :class:`~rover_opt.rover.stability.FreeSideSlope`
written as a feasibility problem: smooth, its motions parameterized once at the route's
start."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import casadi as ca

from rover_opt.rover.dynamics import GRAVITY
from rover_opt.rover.stability import FreeSideSlope

if TYPE_CHECKING:
    from rover_opt.rover.dynamics import RoverModel


class SideSlopeRows:
    """The rows' builder for one model: its pairs, track and the sided motions' function.

    Attributes
    ----------
    n : int
        Unknowns per node (one ΔN per wheel pair).
    """

    def __init__(self, model: RoverModel, alpha_deg: float):
        self.model, self.alpha = model, float(alpha_deg)
        self.free = FreeSideSlope(model)
        lo, _ = model.kin.route(model.theta0)
        c0 = model.kin.assemble(lo, model.theta0, model.kin.guess(lo))
        self.work = self.free.work_function(c0)
        self.pairs = self.free.pairs
        self.n = len(self.pairs)

    def rows(self, c: Any, theta: Any, N: Any, dN: Any, weight: float
             ) -> tuple[list, list[str], list, list[str]]:
        """Equalities and inequalities (with names) at coordinates ``c`` for the planar
        normal forces ``N`` (N) and the unknowns ``dN`` (units of ``weight``, N)."""
        m, names = self.model, self.model.rover.wheel_names
        w = self.work(c, theta)
        out = m.cg(c=c, theta=theta)
        ground = m.kin.contact_fun(c=c, theta=theta)["ground"]
        h = out["cg"][1] - ca.dot(N, ground[1, :].T) / ca.sum1(N)
        roll = self.free.track * ca.sum1(dN) \
            - GRAVITY * out["mass"] / weight * h * math.tan(math.radians(self.alpha))
        eq = [ca.mtimes(w, dN), roll]
        eq_names = [f"side slope: no work in sided motion {k}" for k in range(w.shape[0])] \
            + ["side slope: roll balance"]
        ineq, ineq_names = [], []
        for k, j in enumerate(self.pairs):
            ineq += [N[j] / (2 * weight) - dN[k], N[j] / (2 * weight) + dN[k]]
            ineq_names += [f"side slope {names[j]}-left keeps its load",
                           f"side slope {names[j]}-right keeps its load"]
        return eq, eq_names, ineq, ineq_names

    def start(self, C: Any, theta: Any, N: Any, weight: float) -> Any:
        """ΔN (n_nodes, n) at states ``C`` with loads ``N`` (n_nodes, nw): the least-squares
        solution of the equalities (the NLP starts infeasible where the limit is not met)."""
        import numpy as np

        m = self.model
        out = np.zeros((len(C), self.n))
        for i, c in enumerate(C):
            w = np.asarray(self.work(c, theta))
            cg = m.cg(c=c, theta=theta)
            y = np.asarray(m.kin.contact_fun(c=c, theta=theta)["ground"])[1]
            h = float(np.asarray(cg["cg"]).ravel()[1]) - float(np.dot(N[i], y) / N[i].sum())
            rhs = GRAVITY * float(cg["mass"]) / weight * h * math.tan(math.radians(self.alpha))
            A = np.vstack([w, self.free.track * np.ones((1, self.n))])
            b = np.r_[np.zeros(w.shape[0]), rhs]
            out[i] = np.linalg.lstsq(A, b, rcond=None)[0]
        return out


__all__ = ["SideSlopeRows"]
