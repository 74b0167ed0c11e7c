"""Ground forces by a second, independent formulation: Lagrange multipliers.

:class:`~rover_opt.rover.dynamics.RoverModel` finds N_j and f_j by Kane's virtual speeds (paper
§IV.6). Here the same forces come from a different route, used to validate it: the
extended coordinates z = [c, ζ, φ] (closure coordinates, normal offsets of the wheel
centres, absolute wheel angles) are treated as free, every closure, non-penetration and
rolling condition is an acceleration-level constraint with a multiplier, and the saddle-point
system

    [ M_z  −Jᵀ ] [ z̈ ]   [ Q(τ) − h ]
    [ J     0  ] [ λ  ] = [ −J̇·ż     ]

is solved numerically. The multipliers of the non-penetration rows are N_j, those of the
rolling rows f_j. Nothing here uses G, H, partial velocities or the virtual speeds.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rover_opt.rover.dynamics import GRAVITY, RoverModel


@dataclass(frozen=True)
class LagrangeResult:
    """Accelerations and contact forces of the multiplier formulation.

    Attributes
    ----------
    udot : float
        Acceleration of the reference wheel centre along its path, m/s².
    N, f : ndarray
        Normal and friction forces per planar wheel, N.
    """

    udot: float
    N: np.ndarray
    f: np.ndarray


class LagrangeContact:
    """Builds the saddle-point system once for a model."""

    def __init__(self, model: RoverModel):
        self.model = model
        R, kin = model.rover, model.kin
        S = kin.sym
        nw, nc = model.nw, model.nc
        phi_w = ca.SX.sym("phi", nw)
        z = ca.vertcat(S.c, S.zeta, phi_w)
        zd = ca.SX.sym("zd", nc + 2 * nw)
        tau = ca.SX.sym("tau", nw)
        nz = nc + 2 * nw
        na_idx = {a: nw + i for i, a in enumerate(R.angles)}
        Mz = ca.SX.zeros(nz, nz)
        h = ca.SX.zeros(nz)
        Q = ca.SX.zeros(nz)
        for el in model.elements:
            Xz = ca.jacobian(el.X, z)
            Mz += el.m * ca.mtimes(Xz.T, Xz)
            h += el.m * ca.mtimes(Xz.T, ca.jtimes(ca.mtimes(Xz, zd), z, zd))
            Q -= el.m * GRAVITY * Xz[1, :].T
            k = el.angle if el.wheel is None else nc + nw + el.wheel
            Mz[k, k] += el.I
        for sp in model.springs:
            Q -= sp.generalized_force(ca.jacobian(sp.R, z)).T
        for j, w in enumerate(R.wheels):
            Q[na_idx[w.carrier]] += tau[j]
            Q[nc + nw + j] -= tau[j]
        rows = [ca.jacobian(S.phi, z)]
        for j, w in enumerate(R.wheels):
            Xc = ca.jacobian(S.points[w.centre], z)
            _, et, n = S.contact[j]
            rows.append(ca.mtimes(n.T, Xc))
            e_phi = ca.SX.zeros(1, nz)
            e_phi[nc + nw + j] = S.r
            rows.append(ca.mtimes(et.T, Xc) + e_phi)
        J = ca.vertcat(*rows)
        Jdot_zd = ca.jtimes(ca.mtimes(J, zd), z, zd)
        sub = [ca.substitute(e, S.zeta, ca.DM.zeros(nw)) for e in (Mz, h, Q, J, Jdot_zd)]
        self.system = ca.Function("lagrange_system", [S.c, phi_w, zd, tau, S.theta], sub,
                                  ["c", "phi", "zd", "tau", "theta"],
                                  ["Mz", "h", "Q", "J", "Jdot_zd"])
        self.n_loop = S.phi.shape[0]

    def solve(self, c: np.ndarray, u: float, tau: np.ndarray,
              theta: np.ndarray | None = None) -> LagrangeResult:
        """Accelerations and contact forces at an assembled state moving at speed ``u``."""
        m = self.model
        th = m.theta0 if theta is None else theta
        nw = m.nw
        G = m.kin.rates(c, th)
        cd = G * u
        r = m.param(m.rover.wheel_radius, th)
        rr = m.kin.rho_fun(c=c, theta=th)
        rho, drho = (np.asarray(rr[k]).ravel() for k in ("rho", "drho_dx"))
        phid = -rho * cd[:nw] / r
        zd = np.concatenate([cd, np.zeros(nw), phid])
        out = self.system(c=c, phi=np.zeros(nw), zd=zd, tau=tau, theta=th)
        Mz, h, Q, J, Jd = (np.asarray(out[k]) for k in ("Mz", "h", "Q", "J", "Jdot_zd"))
        nz, nj = Mz.shape[0], J.shape[0]
        K = np.block([[Mz, -J.T], [J, np.zeros((nj, nj))]])
        rhs = np.concatenate([(Q - h).ravel(), -Jd.ravel()])
        sol = np.linalg.solve(K, rhs)
        zdd, lam = sol[:nz], sol[nz:]
        contact = lam[self.n_loop:]
        N, f = contact[0::2], contact[1::2]
        s = m.kin.ref
        # u = ρ(x_s)·ẋ_s, so u̇ = ρ·ẍ_s + ρ'·ẋ_s².
        return LagrangeResult(rho[s] * zdd[s] + drho[s] * cd[s] ** 2, N, f)
