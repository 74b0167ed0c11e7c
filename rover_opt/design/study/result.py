"""What a study produces: :class:`StudySummary` (summary.json, one definition for a single
terrain and a course, read by the CLI, compare and sweeps), :class:`StudyRuns` (the
simulator's re-runs behind it) and :class:`StudyResult`."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rover_opt.design.nlp import DesignResult
from rover_opt.design.verify import Metrics
from rover_opt.rover.dynamics import RoverModel

#: Fields that only some studies have (a course, a free speed profile): left out of
#: summary.json when None. Every other field is always written, null included.
OPTIONAL = frozenset({"aggregate", "scenario_objectives", "path", "per_terrain",
                      "nlp_objectives_at_nodes", "initial_violations", "traversal_time_s",
                      "speed_profile", "training_seeds", "in_sample", "out_of_sample"})


@dataclass(frozen=True)
class StudySummary:
    """The outcome of a study as summary.json holds it (field order = the file's key order).

    Metrics (``initial``, ``optimized``) are the simulator's re-run on the fine grid, by the
    names of :data:`~rover_opt.design.verify.METRIC_NAMES`; a course's are the worst over its
    terrains, with each terrain's in ``per_terrain``.

    Attributes
    ----------
    study, status, solver_status : str
        The study's name; 'optimal' only when Ipopt succeeded and the re-run met every limit;
        Ipopt's return status.
    objective : float
        The NLP's objective (normalized weighted sum).
    objective_weights : dict
    aggregate, scenario_objectives : str, dict
        A course's aggregate (sum or worst) and each scenario's objective; None otherwise.
    solve_seconds, build_seconds, wall_seconds : float
        s.
    iterations, n_variables, n_constraints : int
    compiled_callbacks : bool or None
        Whether the NLP's derivative callbacks ran as compiled C.
    nodes, verification_states : int
    path : dict or None
        The wheel-centre path (offset or envelope, its smoothing); one terrain only.
    initial, optimized : dict
        Metric name → value.
    per_terrain : dict or None
        A course: per scenario its weight, overrides, terrain, path, metrics, violations.
    nlp_objectives_at_nodes : dict or None
        The objectives as the NLP saw them at its nodes; one terrain only.
    design : dict
        The study's design variables at the optimum.
    design_sensitivity : dict or None
        :func:`~rover_opt.design.study.pipeline.sensitivity_table`; None for a course.
    binding_constraints, verification_violations : list of str
    initial_violations : list of str or None
    traversal_time_s : float or None
        s, the optimized design's re-run; one terrain only.
    speed_profile : dict or None
        A free profile's extras (baseline at constant speed, forward run).
    """

    study: str
    status: str
    solver_status: str
    objective: float
    objective_weights: dict[str, float]
    solve_seconds: float
    build_seconds: float
    wall_seconds: float
    iterations: int
    n_variables: int
    n_constraints: int
    compiled_callbacks: bool | None
    nodes: int
    verification_states: int
    initial: dict[str, float]
    optimized: dict[str, float]
    design: dict[str, float]
    design_sensitivity: dict | None
    binding_constraints: list[str]
    verification_violations: list[str]
    aggregate: str | None = None
    scenario_objectives: dict[str, float] | None = None
    path: dict | None = None
    per_terrain: dict[str, dict] | None = None
    nlp_objectives_at_nodes: dict[str, float] | None = None
    initial_violations: list[str] | None = None
    traversal_time_s: float | None = None
    speed_profile: dict | None = None
    #: A ground class (docs/model.md §20): the training seeds, the optimized design's
    #: statistics over them, and over fresh seeds (:mod:`.out_of_sample`).
    training_seeds: list[int] | None = None
    in_sample: dict | None = None
    out_of_sample: dict | None = None

    #: The key order of summary.json.
    ORDER = ("study", "status", "solver_status", "objective", "objective_weights", "aggregate",
             "scenario_objectives", "solve_seconds", "build_seconds", "wall_seconds",
             "iterations", "n_variables", "n_constraints", "compiled_callbacks", "nodes",
             "verification_states", "path", "initial", "optimized", "per_terrain",
             "nlp_objectives_at_nodes", "design", "design_sensitivity", "binding_constraints",
             "verification_violations", "initial_violations", "traversal_time_s",
             "speed_profile", "training_seeds", "in_sample", "out_of_sample")

    def to_dict(self) -> dict[str, Any]:
        """The summary as a mapping in summary.json's key order (fields a study does not have
        left out)."""
        return {k: getattr(self, k) for k in self.ORDER
                if not (k in OPTIONAL and getattr(self, k) is None)}

    def to_json(self) -> str:
        """summary.json's text: strict JSON (non-finite floats as "inf", "-inf" or null)."""
        return json.dumps(strict_json(self.to_dict()), indent=2, default=_json,
                          allow_nan=False)

    def reasons(self) -> list[str]:
        """Why the study is not optimal, for a one-line report: the binding constraints of an
        unconverged solve, the re-run's violations otherwise, and always the solver's
        status."""
        why = self.binding_constraints if self.status in ("infeasible", "not_converged") \
            else self.verification_violations
        return [f"Ipopt: {self.solver_status}"] + list(why[:5])


@dataclass
class StudyRuns:
    """The simulator's re-runs behind a study's metrics: the model, the initial parameters,
    and (route, per-state table) of the initial and the optimized design (None, None if the
    optimized design could not be assembled)."""

    model: RoverModel
    theta0: np.ndarray
    initial: tuple
    optimized: tuple
    theta: np.ndarray | None = None   # the optimized design's parameters (a course's: its own)
    #: A free profile's baseline (constant speed m/s, per-state table) and forward-run series.
    baseline: tuple | None = None
    forward: pd.DataFrame | None = None


@dataclass
class StudyResult:
    """What :func:`run_study` produced: the status ('optimal' only when verified), the NLP's
    result, the re-run metrics of both designs, the summary (summary.json), the run folder and
    the re-runs themselves."""

    status: str
    success: bool
    design: DesignResult
    initial: Metrics
    optimized: Metrics
    summary: StudySummary
    folder: Path | None = None
    runs: StudyRuns | None = field(default=None, repr=False)
    #: A course's re-runs: scenario name → StudyRuns (None for one terrain).
    course: dict | None = field(default=None, repr=False)


def strict_json(o: Any) -> Any:
    """``o`` with non-finite floats as strict JSON allows them: "inf", "-inf", null (NaN)."""
    if isinstance(o, float) and not math.isfinite(o):
        return None if math.isnan(o) else ("inf" if o > 0 else "-inf")
    if isinstance(o, dict):
        return {k: strict_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [strict_json(v) for v in o]
    if isinstance(o, np.floating):
        return strict_json(float(o))
    return o


def _json(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
