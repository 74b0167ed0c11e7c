"""The constant (linear) rows' Jacobians of the design NLP (:mod:`.transcription`), as sparse
DM triplets: the consensus between nodes, the peak-torque epigraph and a free speed profile's
u² between nodes; and the nodes' quadrature weights."""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from rover_opt.design.nlp.node import NodeLayout

#: Where within each interval a free profile's speed bounds are imposed besides the nodes.
INTERIOR_FRACTIONS = (0.25, 0.5, 0.75)


def interior_jacobian(xs: np.ndarray, layout: NodeLayout, n: int, nxn: int, N: int) -> ca.DM:
    """Rows giving u² at the fractions f of every interval: b_i + b′_i·f·h + ½·(b′_{i+1} −
    b′_i)·f²·h (the profile of :class:`~rover_opt.design.speed.SpeedProfile`)."""
    L, ds, fr = layout, np.diff(xs), INTERIOR_FRACTIONS
    r_, c_, v_ = [], [], []
    for i in range(n - 1):
        h = ds[i]
        for k, f in enumerate(fr):
            row = i * len(fr) + k
            for col, val in ((i * nxn + L["u2"].start, 1.0),
                             (i * nxn + L["du2"].start, f * h - 0.5 * f**2 * h),
                             ((i + 1) * nxn + L["du2"].start, 0.5 * f**2 * h)):
                r_.append(row)
                c_.append(col)
                v_.append(val)
    return ca.DM.triplet(r_, c_, ca.DM(v_), (n - 1) * len(fr), N)


def consensus_jacobian(n: int, nxn: int, zr: list[int]) -> ca.DM:
    """Rows x_{i+1}[zr] − x_i[zr] (every node's copy of the shared entries equals the next)."""
    N, k = n * nxn + 1, len(zr)
    rows, cols, vals = [], [], []
    for i in range(n - 1):
        for r, row in enumerate(zr):
            rows += [i * k + r] * 2
            cols += [(i + 1) * nxn + row, i * nxn + row]
            vals += [1.0, -1.0]
    return ca.DM.triplet(rows, cols, ca.DM(vals), k * (n - 1), N)


def peak_jacobian(counts: list[int], n: int, nxn: int, t0: int) -> ca.DM:
    """Rows ±τ_j/n_j − T of the peak-torque epigraph (T the last unknown, τ at ``t0`` of each
    node's block)."""
    nw, N = len(counts), n * nxn + 1
    rows, cols, vals = [], [], []
    for i in range(n):
        for j in range(nw):
            r = i * nw + j
            for sgn, off in ((1.0, 0), (-1.0, nw * n)):
                rows += [off + r, off + r]
                cols += [i * nxn + t0 + j, N - 1]
                vals += [sgn / counts[j], -1.0]
    return ca.DM.triplet(rows, cols, ca.DM(vals), 2 * nw * n, N)


def trapezoid_weights(xs: np.ndarray) -> np.ndarray:
    """Trapezoidal weights of nodes ``xs`` (m)."""
    ds = np.diff(xs)
    w = np.zeros(len(xs))
    w[:-1] += ds / 2
    w[1:] += ds / 2
    return w


def interval_maxima(xs: np.ndarray, g: Callable[[np.ndarray], np.ndarray],
                    per_interval: int = 20) -> np.ndarray:
    """Per node, the largest ``g`` (sampled) on its two intervals: with g = ds/dσ the
    acceleration rows hold between nodes too."""
    n = len(xs)
    fine = np.linspace(xs[0], xs[-1], (n - 1) * per_interval + 1)
    gv = g(fine)
    per = np.array([gv[i * per_interval:(i + 1) * per_interval + 1].max()
                    for i in range(n - 1)])
    return np.maximum(np.append(per, per[-1]), np.insert(per, 0, per[0]))
