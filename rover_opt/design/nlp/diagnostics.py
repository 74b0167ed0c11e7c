"""What a solve tells beyond the optimum: the constraints that bind (or are violated) and
the design sensitivities from the bound multipliers."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rover_opt.design.nlp.solution import DesignSolution
    from rover_opt.design.nlp.transcription import DesignTranscription


def binding_constraints(prob: DesignTranscription, x: np.ndarray, sol: DesignSolution,
                        feasible: bool, top: int = 8) -> list[str]:
    """The most violated constraints (``feasible`` False) or the active ones (True), by name,
    with where along the route."""
    v = prob.node_values(x)
    g, eq = v["ineq"], np.abs(v["eq"])
    names = prob.nodes.ineq_names
    xs, ref = prob.xs, prob.model.kin.position_name
    out: list[str] = []
    at_bound = [f"{var.name} at its {side} bound" for var in prob.free
                if (side := var.bound_at(sol.design[var.name])) is not None]
    if not feasible:
        viol = np.minimum(g, 0)
        for flat in np.argsort(viol, axis=None)[:top]:
            i, j = np.unravel_index(flat, g.shape)
            if viol[i, j] < -1e-6:
                out.append(f"{names[i]} at {ref}={xs[j]:.3f} m violated by {-viol[i, j]:.3g}")
        eqn = prob.nodes.eq_names
        for flat in np.argsort(-eq, axis=None)[:3]:
            i, j = np.unravel_index(flat, eq.shape)
            if eq[i, j] > 1e-6:
                out.append(f"{eqn[i]} residual {eq[i, j]:.3g} at {ref}={xs[j]:.3f} m")
        gall = np.asarray(prob.functions["g"](x)).ravel()
        # The bounds of the solve (a profile's time target and ε-constraints included).
        lbg, ubg = getattr(prob, "bounds_used", (prob.rows.lbg, prob.rows.ubg))
        worst = np.maximum(lbg - gall, gall - ubg)
        for blk in prob.rows.blocks:
            if blk.name == "nodes":
                continue
            w = worst[blk.rows]
            if w.size and w.max() > 1e-6:
                k = int(np.argmax(w))
                out.append(f"{blk.label(k)} violated by {w[k]:.3g}")
        return out + at_bound
    seen: dict[str, list[float]] = {}
    for i, j in np.argwhere(g < 1e-5):
        seen.setdefault(names[i], []).append(float(xs[j]))
    for nm, where in seen.items():
        if nm.startswith("braking power"):  # the battery's bookkeeping, not a limit
            continue
        out.append(f"{nm} active at {len(where)} node(s), {ref} in "
                   f"[{min(where):.3f}, {max(where):.3f}] m")
    return out + at_bound


def design_sensitivity(prob: DesignTranscription, lam_x: np.ndarray, p: np.ndarray,
                       cg_rms: float) -> dict[str, float]:
    """∂(optimal objective)/∂θ_k of the free parameters, from the bound multipliers.

    Nonzero only where a parameter's bound is active: then it says how much the optimum
    would gain per unit of relaxing that bound (∇f + Jᵀλ_g + λ_x = 0). Units: those of the
    objective per unit of the parameter (J/m, N·m/m, m/m; J/(N/m) for a stiffness) when one
    objective is weighted, else of the normalized weighted objective.
    """
    L, n = prob.layout, len(prob.xs)
    # Each node's copy of the design has its own bound multipliers: their sum is the total.
    tot = lam_x[: n * L.size].reshape(n, L.size)[:, L["d"]].sum(axis=0)
    one = np.count_nonzero(p) == 1
    # Undo the weight (objective normalization; negative for a maximized objective, whose
    # gain is then its own increase) and the variable scaling.
    w = float(np.sum(p[p != 0])) if one else 1.0
    grad = -tot / w / prob.space.scale
    if one and p[2] > 0:
        # The NLP minimizes the mean squared distance; report d(RMS)/dθ = d(RMS²)/dθ / (2·RMS).
        grad = grad / (2 * max(cg_rms, 1e-150))
    return {v.name: float(grad[k]) for k, v in enumerate(prob.free)}
