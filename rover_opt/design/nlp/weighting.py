"""How a design NLP's objectives are weighted and bounded (docs/model.md §8.2): the weights
over the initial design's values, ε-constraints on the objective rows, and the epigraph
unknowns (μ; on soil the sinkage, slip and drawbar-margin bounds) freed only when their
objective is asked for. A mixin of :class:`~.transcription.DesignTranscription`."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from rover_opt.design.nlp.node import EXTRAS
from rover_opt.design.nlp.soil_rows import FAR_SINKAGE, SOIL_OBJECTIVES

log = logging.getLogger("rover_opt")

#: Objectives maximized rather than minimized: a weight pulls them up, an ε bounds them below.
MAXIMIZED = ("drawbar_margin",)

#: Least |reference value| a maximized objective is normalized by (a margin can start at 0).
MARGIN_SCALE = 0.01


class ObjectiveWeighting:
    """Weights, ε-constraints and the free epigraphs of a transcription (see the module).
    Uses the transcription's ``functions``, ``rows``, ``layout``, ``limits``, ``warm``,
    ``soil``, ``objective_names``, ``extras`` and bounds."""

    objective_names: tuple[str, ...]
    extras: tuple[str, ...]

    def reference_values(self: Any) -> dict[str, float]:
        """Objective values at the initial design (used to normalize the weights)."""
        if not hasattr(self, "_ref"):
            vals = [float(v) for v in self.functions["objectives"](self.x0())]
            E, T, C, _, Tt = vals[:5]
            self._ref = {"energy": E, "peak_torque": T, "cg_straightness": C ** 0.5,
                         "traversal_time": Tt,
                         # A design that needs no friction at its start (flat ground at rest)
                         # is normalized by the rover's μ instead of by 0.
                         "friction_required": self.warm.mu_required
                         if self.warm.mu_required > 1e-9 else self.limits.mu}
            for k, v in zip(self.objective_names[5:], vals[5:], strict=True):
                self._ref[k] = v
            if self.soil is not None:  # the start's own bounds, not the fixed ones
                start = self.soil_start
                self._ref.update(sinkage=start.max_sinkage, slip=start.max_slip)
                if self.soil.margin:
                    self._ref["drawbar_margin"] = max(abs(start.min_margin), MARGIN_SCALE)
        return self._ref

    def objective_scales(self: Any) -> np.ndarray:
        """What each objective row is divided by: its value at the initial design (the CG
        row is a mean square: squared), at least 1e-12."""
        ref = self.reference_values()
        return np.array([max(abs(ref[k]) ** (2 if k == "cg_straightness" else 1), 1e-12)
                         for k in self.objective_names])

    def weights_vector(self: Any, weights: dict[str, float]) -> np.ndarray:
        """The parameter ``p`` of the NLP: each weight over its objective's initial value
        (negative for a maximized one)."""
        self._known(weights)
        sign = np.array([-1.0 if k in MAXIMIZED else 1.0 for k in self.objective_names])
        return np.array([weights.get(k, 0.0) for k in self.objective_names]) * sign \
            / self.objective_scales()

    def _known(self: Any, names: dict) -> None:
        for k in names:
            if k not in self.objective_names:
                hint = (f" (an NLP built with extras=({k!r},) carries it)" if k in EXTRAS
                        else " (an NLP on soft soil carries it)" if k in SOIL_OBJECTIVES
                        else "")
                raise ValueError(f"unknown objective {k!r}{hint}; allowed: "
                                 f"{', '.join(self.objective_names)}")

    def setup(self: Any, weights: dict[str, float],
              eps_constraints: dict[str, float] | None = None,
              x0: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """``(p, x0, lbx, ubx, lbg, ubg)`` of a solve: the weights vector, the start and the
        bounds (the friction coefficient, and on soil each bound of sinkage, slip and margin,
        freed when its objective is weighted or ε-bounded; ε bounds a maximized objective
        from below)."""
        eps_constraints = eps_constraints or {}
        self._known(eps_constraints)
        p = self.weights_vector(weights)
        lbg, ubg = self.rows.lbg, self.rows.ubg
        obj_rows = self.rows["objectives"]
        for k, eps in eps_constraints.items():
            i = obj_rows.start + self.objective_names.index(k)
            if k in MAXIMIZED:
                lbg[i] = eps
            else:
                ubg[i] = eps**2 if k == "cg_straightness" else eps
        if self.limits.max_mass is not None:  # the mass constraint: the mass row's bound
            i_m = obj_rows.start + self.objective_names.index("mass")
            ubg[i_m] = min(ubg[i_m], self.limits.max_mass)
        i_time = obj_rows.start + self.objective_names.index("traversal_time")
        if self.target_time is not None:  # a free profile of given mean speed or time
            lbg[i_time] = ubg[i_time] = self.target_time
        if x0 is not None and np.size(x0) != self.n_variables:
            # e.g. a sweep store written before the NLP's layout changed: its points' results
            # stand (the same model), but their vectors cannot start this problem
            log.info("warm start of %d entries does not fit this NLP's %d; starting from the "
                     "initial design", np.size(x0), self.n_variables)
            x0 = None
        x0 = (self.x0() if x0 is None else np.asarray(x0, float)).copy()
        lbx, ubx = self.lbx.copy(), self.ubx.copy()

        def asked(name: str) -> bool:
            return weights.get(name, 0) > 0 or name in eps_constraints

        def fix(entries: np.ndarray, value: float, slot: str, k: int = 0) -> None:
            """An epigraph not asked for: fixed, and its consensus rows (with no free
            variable, they would make the KKT system singular) switched off."""
            x0[entries] = lbx[entries] = ubx[entries] = value
            cr = self.rows["consensus"].start + self.consensus_rows(slot, k)
            lbg[cr], ubg[cr] = -np.inf, np.inf

        mu_sl = self.slot_entries("mu")
        if asked("friction_required"):
            # The friction coefficient is free: the least a design needs, up to the rover's.
            lbx[mu_sl] = 0.0
            x0[mu_sl] = np.clip(x0[mu_sl], 0.0, self.limits.mu)
            if np.all(x0[mu_sl] == self.limits.mu):
                x0[mu_sl] = min(self.warm.mu_required, self.limits.mu)
        else:
            fix(mu_sl, self.limits.mu, "mu")
        if self.soil is not None:
            if not asked("sinkage"):
                fix(self.slot_entries("soil_bounds", 0), FAR_SINKAGE, "soil_bounds", 0)
            if not asked("slip"):
                fix(self.slot_entries("soil_bounds", 1), self.soil.max_slip, "soil_bounds", 1)
        self.bounds_used = (lbg.copy(), ubg.copy())
        return p, x0, lbx, ubx, lbg, ubg


__all__ = ["MAXIMIZED", "ObjectiveWeighting"]
