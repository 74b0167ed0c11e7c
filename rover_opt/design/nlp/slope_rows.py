"""The side slope with the suspension free as node rows of the design NLP (docs/model.md
§19.1): per node the lateral load shift ΔN of each wheel pair (unknowns, in units of the
rover's weight) that does no work in the sided links' motions and balances the roll moment
of gravity tilted sideways by the limit α0, and rows keeping every wheel of a pair loaded:
N_j/2 ± ΔN_j ≥ 0. "No work in any sided motion" is ΔN ⊥ null(A), written with multipliers μ
(unknowns too, one per independent row of A, picked once at the route's start): Aᵀ·μ = F(ΔN),
F carrying ΔN_j at the lift ζ_j of pair j. The condition is the LP of
:class:`~rover_opt.rover.stability.FreeSideSlope` as a smooth feasibility problem, its rows
bilinear in μ and the closure's Jacobian (no symbolic inverse)."""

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
        self.rows_A = self.free.independent_rows(c0)
        self.A = self.free.matrix_function(self.rows_A)
        self.pairs = self.free.pairs
        self.n_pairs = len(self.pairs)
        self.n = self.n_pairs + len(self.rows_A)  # [ΔN, μ] per node

    def rows(self, c: Any, theta: Any, N: Any, x: Any, weight: float
             ) -> tuple[list, list[str], list, list[str]]:
        """Equalities and inequalities (with names) at coordinates ``c`` for the planar
        normal forces ``N`` (N) and the unknowns ``x`` = [ΔN (units of ``weight``), μ]."""
        m, names, kin = self.model, self.model.rover.wheel_names, self.model.kin
        dN, mu = x[:self.n_pairs], x[self.n_pairs:]
        A = self.A(c, theta)
        F = ca.SX.zeros(A.shape[1])
        for k, j in enumerate(self.pairs):
            F[kin.nc + j] = dN[k]
        out = m.cg(c=c, theta=theta)
        ground = m.kin.contact_fun(c=c, theta=theta)["ground"]
        h = out["cg"][1] - ca.dot(N, ground[1, :].T) / ca.sum1(N)
        roll = self.free.track * ca.sum1(dN) \
            - GRAVITY * out["mass"] / weight * h * math.tan(math.radians(self.alpha))
        eq = [ca.mtimes(A.T, mu) - F, roll]
        eq_names = [f"side slope: no work along coordinate {k}" for k in range(A.shape[1])] \
            + ["side slope: roll balance"]
        ineq, ineq_names = [], []
        for k, j in enumerate(self.pairs):
            ineq += [N[j] / (2 * weight) - dN[k], N[j] / (2 * weight) + dN[k]]
            ineq_names += [f"side slope {names[j]}-left keeps its load",
                           f"side slope {names[j]}-right keeps its load"]
        return eq, eq_names, ineq, ineq_names

    def start(self, C: Any, theta: Any, N: Any, weight: float) -> Any:
        """[ΔN, μ] (n_nodes, n) at states ``C`` with loads ``N`` (n_nodes, nw): ΔN by least
        squares of its equalities, μ by least squares of Aᵀ·μ = F (the NLP starts infeasible
        where the limit is not met)."""
        import numpy as np

        m, nc = self.model, self.model.kin.nc
        out = np.zeros((len(C), self.n))
        for i, c in enumerate(C):
            w = self.free.work(c, theta)
            cg = m.cg(c=c, theta=theta)
            y = np.asarray(m.kin.contact_fun(c=c, theta=theta)["ground"])[1]
            h = float(np.asarray(cg["cg"]).ravel()[1]) - float(np.dot(N[i], y) / N[i].sum())
            rhs = GRAVITY * float(cg["mass"]) / weight * h * math.tan(math.radians(self.alpha))
            A = np.vstack([w, self.free.track * np.ones((1, self.n_pairs))])
            b = np.r_[np.zeros(w.shape[0]), rhs]
            dN = np.linalg.lstsq(A, b, rcond=None)[0]
            F = np.zeros(nc + m.nw)
            F[nc + np.array(self.pairs)] = dN
            At = np.asarray(self.A(c, theta)).T
            out[i] = np.r_[dN, np.linalg.lstsq(At, F, rcond=None)[0]]
        return out


__all__ = ["SideSlopeRows"]
