"""The stress rows' helpers of the design NLP (docs/model.md §17.4): which of the frames'
balance rows a node keeps for its pin forces, and which sections get stress rows at all."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from rover_opt.core.expr import names_in
from rover_opt.rover.stress import route_stresses, stress_solver

if TYPE_CHECKING:
    from rover_opt.design.limits import Limits
    from rover_opt.rover.dynamics import RoverModel


def independent_rows(model: RoverModel, joints: Any) -> list[int]:
    """Rows of the frames' balance A·F = b, as many as F has entries, that are independent at
    the description's rest pose: greedily, the row that adds the most to the span of those
    already taken (a pivoted Gram–Schmidt of Aᵀ), listed in their original order."""
    th = model.theta0
    c0 = model.kin.assemble(model.kin.route(th)[0], th)
    rates = model.rates(c=c0, theta=th)
    nw = model.nw
    A = np.asarray(joints.system(c=c0, G=rates["G"], H=rates["H"], theta=th, u=0.0, udot=0.0,
                                 tau=np.zeros(nw), N=np.zeros(nw), f=np.zeros(nw))["A"])
    n = A.shape[1]
    rest = A / np.maximum(np.linalg.norm(A, axis=1, keepdims=True), 1e-300)
    keep: list[int] = []
    for _ in range(n):
        norms = np.linalg.norm(rest, axis=1)
        norms[keep] = -1.0
        k = int(np.argmax(norms))
        if norms[k] < 1e-9:
            raise ValueError(f"{model.rover.source}: the pin forces are statically "
                             "indeterminate at the rest pose")
        keep.append(k)
        q = rest[k] / norms[k]
        rest = rest - np.outer(rest @ q, q)
    return sorted(keep)


#: A section gets stress rows when its margin (σ_allow − σ)/σ_allow is below this at some node
#: of the start: far from its limit, a row only costs time; the re-run checks every section.
STRESS_NEAR = 0.5


def near_sections(model: RoverModel, warm: Any, theta: np.ndarray, speed: float,
                  limits: Limits, free: set[str]) -> tuple[int, ...]:
    """Indices (in :attr:`~rover_opt.rover.stress.StressSolver.sections`) of the sections
    within :data:`STRESS_NEAR` of their allowable stress at some node of the start ``warm``
    (:class:`~.warmstart.WarmStart`: its states and traction torques at ``speed``), and every
    section of a link whose tube size depends on a ``free`` parameter (its stress may change
    by any factor)."""
    st = model.rover.structure
    sized = {ln.name for ln in st.links
             if any(isinstance(e, str) and names_in(e) & free
                    for e in (st.sections[ln.section].outer, st.sections[ln.section].wall))}
    always = {k for k, r in enumerate(stress_solver(model).sections) if r.link in sized}
    T = model.evaluate_route(warm.C, theta)
    tau = np.array([tr.tau for tr in warm.traction])
    worst: dict[int, float] = {}
    for res in route_stresses(model, warm.C, theta, T, np.full(len(warm.C), speed), tau,
                              limits.safety_factor):
        for k, sec in enumerate(res.sections):
            if sec.margin is not None:
                worst[k] = min(worst.get(k, np.inf), sec.margin)
    return tuple(k for k, v in sorted(worst.items()) if v < STRESS_NEAR or k in always)


__all__ = ["STRESS_NEAR", "independent_rows", "near_sections"]
