"""The design NLP's Hessian of the Lagrangian (docs/model.md §8): block-diagonal over the
nodes, each block the node's own function with its rows' multipliers, plus the battery's
end terms (the motors' work as a change of mechanical energy) on the first and last block."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np


def lagrangian_hessian(self: Any, Xn: ca.MX, p: ca.MX, lam_f: ca.MX,
                       lg: ca.MX, W_: ca.DM, ds: np.ndarray, hess: ca.Function) -> ca.MX:
    """The upper triangle of ∇²(λ_f·f + λ_g·g), block-diagonal over nodes: each node's
    part of the Lagrangian gets its own rows' multipliers (linear rows contribute nothing).

    ``self`` is the :class:`~.transcription.DesignTranscription` whose rows and node
    functions it uses, ``Xn`` the node blocks (columns), ``p`` the weights, ``W_`` the
    quadrature weights, ``ds`` the node spacing and ``hess`` the node's Hessian function
    (compiled or not)."""
    n, rows = len(self.xs), self.rows
    nxn, ng, k = self.layout.size, self.node.ng, self.model.nc - 1
    LN = ca.reshape(lg[rows["nodes"]], ng, n)
    le = lg[rows["cg_line"]]
    LE = ca.horzcat(ca.vertcat(le[0:2], ca.MX(2, 1)), ca.MX(4, max(n - 2, 0)),
                    ca.vertcat(ca.MX(2, 1), le[2:4]))
    LC = ca.reshape(lg[rows["continuity"]], k, n - 1)
    zc = ca.MX(k, 1)
    # Node i appears in continuity rows i (as the left end) and i−1 (as the right end).
    LCl, LCr = ca.horzcat(LC, zc), ca.horzcat(zc, LC)
    Dl, Dr = ca.DM(np.append(ds, 0.0)).T, ca.DM(np.insert(ds, 0, 0.0)).T
    WQ = -0.5 * (LCl * ca.repmat(Dl, k, 1) + LCr * ca.repmat(Dr, k, 1))
    WH = (-LCl * ca.repmat(Dl**2 / 12, k, 1) + LCr * ca.repmat(Dr**2 / 12, k, 1))
    mu_obj = lg[rows["objectives"]]
    nx = len(self.extras)
    wX = lam_f * p[5:5 + nx] + mu_obj[5:5 + nx] if nx else ca.MX(0, 1)
    soil = {}
    if self.node.soil:  # rows +τ_phys − T then −τ_phys − T, node-major within each half
        lp = lg[rows["peak_torque"]]
        half = lp.shape[0] // 2
        soil = {"wP": ca.reshape(lp[:half] - lp[half:], self.model.nw, n)}
    Hb = hess.map(n)(x=Xn, s=ca.DM(self.xs).T, w=W_, g=self._g_hat,
                     lam_g=LN, lam_e=LE,
                     wE=lam_f * p[0] + mu_obj[0], wC=lam_f * p[2] + mu_obj[2],
                     wq=WQ, wh=WH, wT=lam_f * p[4] + mu_obj[4], wX=wX, **soil)["hess"]
    blocks = ca.horzsplit(Hb, nxn)
    if self.node.ends is not None:  # ±B at the route's ends (the motors' work)
        ib = self.extras.index("battery_energy")
        eh = self.node.ends_hess
        blocks[0] = blocks[0] + eh(x=Xn[:, 0], s=float(self.xs[0]), w=-wX[ib])["hess"]
        blocks[-1] = blocks[-1] + eh(x=Xn[:, n - 1], s=float(self.xs[-1]),
                                     w=wX[ib])["hess"]
    return ca.diagcat(*blocks, ca.MX(1, 1))


__all__ = ["lagrangian_hessian"]
