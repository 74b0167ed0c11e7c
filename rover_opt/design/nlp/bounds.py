"""The bounds of the design NLP's decision vector (:mod:`.transcription`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from rover_opt.design.nlp.soil_rows import entry_bounds


def variable_bounds(prob: Any, N: int) -> tuple[np.ndarray, np.ndarray]:
    """The bounds of a :class:`~.transcription.DesignTranscription`'s decision vector (``N``
    entries; ``prob`` is not typed by name, which would make the two modules a cycle): the
    design's box at every node's copy,
    μ fixed (freed by ``setup``), T_peak ≥ 0, a free profile's speed bounds (its ends at the
    cruising speed when asked), the braking shares ≥ 0 and the rates within ``rate_factor``
    of the start's."""
    n, L = len(prob.xs), prob.layout
    lbx, ubx = np.full(N, -np.inf), np.full(N, np.inf)
    lo, hi = prob.space.bounds()

    def per_node(name: str) -> list[slice]:
        return [slice(i * L.size + L[name].start, i * L.size + L[name].stop)
                for i in range(n)]

    for sl in per_node("d"):
        lbx[sl], ubx[sl] = lo, hi
    for sl in per_node("brake"):  # the braking power's share, ≥ 0
        lbx[sl] = 0.0
    for sl in per_node("mu"):  # fixed unless solve() frees it
        lbx[sl], ubx[sl] = prob.limits.mu, prob.limits.mu
    if prob.soil is not None:  # slips within the limit, entry angles short of the axle
        a0, a1 = entry_bounds()
        for sl in per_node("slip"):
            lbx[sl], ubx[sl] = -prob.soil.max_slip, prob.soil.max_slip
        for name in ("th1", "th1m"):
            for sl in per_node(name):
                lbx[sl], ubx[sl] = a0, a1
        for sl in per_node("soil_bounds"):  # Z ≥ 0, 0 ≤ S ≤ s_max (M free)
            lbx[sl.start], lbx[sl.start + 1] = 0.0, 0.0
            ubx[sl.start + 1] = prob.soil.max_slip
    lbx[-1] = 0.0
    if prob.profile is not None:
        for sl in per_node("u2"):
            lbx[sl], ubx[sl] = prob.profile.min**2, prob.profile.max**2
        if prob.profile.ends == "cruise":  # arrive and leave at the same-time speed
            for sl in (per_node("u2")[0], per_node("u2")[-1]):
                lbx[sl] = ubx[sl] = prob.speed**2
    if prob.limits.rate_factor is not None:
        # Keep the linkage away from dead points: near one, dc/dσ and d²c/dσ² blow up
        # (a fold of the closure equations), and nodes could straddle a branch switch.
        unk = prob.model.kin.unknown
        f = prob.limits.rate_factor
        for name, R in (("Gp", prob.warm.G), ("Hp", prob.warm.H)):
            bound = f * np.maximum(np.abs(R[unk]).max(axis=1), 1.0)
            for sl in per_node(name):
                lbx[sl], ubx[sl] = -bound, bound
    return lbx, ubx
