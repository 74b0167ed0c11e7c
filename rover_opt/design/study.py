"""Design studies: a YAML file names the rover, terrain, objective, free parameters with
bounds, and constraints; :func:`run_study` solves the NLP, verifies the optimum with the
simulator and writes a run folder.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from rover_opt.core.config import choice, keys, mapping, number, read_yaml
from rover_opt.core.errors import ConfigError, RoverOptError
from rover_opt.core.runs import RunOwner, staged_folder
from rover_opt.core.util import Progress
from rover_opt.core.version import __version__
from rover_opt.design.nlp import OBJECTIVES, DesignProblem, DesignResult, DesignVariable, Limits
from rover_opt.design.speed import FreeSpeed, parse_speed
from rover_opt.design.verify import (
    METRIC_NAMES,
    TRACKING_TOL,
    Metrics,
    evaluate_design,
    track_profile,
)
from rover_opt.ground.terrain import REFERENCE_TERRAIN, Terrain, load_terrain
from rover_opt.rover.description import RoverDescription, load_rover
from rover_opt.rover.dynamics import GRAVITY, RoverModel

log = logging.getLogger("rover_opt")
CONSTRAINTS = {
    "normal_force": {"min"},
    "friction": {"mu"},
    "motor": {"enabled"},
    "clearance": {"min"},
    "wheel_gap": {"min"},
    "transmission": {"min_deg"},
    "spring_stroke": {"min", "max"},
    "envelope": {"length", "height"},
    "rates": {"factor"},
}
STUDY_KEYS = {"name", "description", "rover", "terrain", "objective", "speed", "nodes",
              "verify_factor", "design", "constraints", "solver", "quick", "route_margin",
              "torques", "terrains", "aggregate"}
TORQUE_MODES = ("optimal", "equal")
# Limits of a study (generous; beyond them a value was mistyped, and the NLP or the
# verification would take hours). The study's speed shares the rover's MAX_SPEED.
MIN_NODES = 5
MAX_NODES = 1000
MIN_VERIFY_FACTOR = 10         # the verification grid is at least 10x the NLP nodes
MAX_VERIFY_FACTOR = 100
MAX_VERIFY_STATES = 100_000    # nodes x verify_factor
MAX_SOLVER_ITER = 100_000
MAX_ROUTE_MARGIN = 10.0        # m
MAX_PROFILE_TIME = 600.0       # s, the longest crossing a free profile may plan (route/min)
MAX_WEIGHT = 1e6               # objective weights (they are normalized anyway)
TOL_RANGE = (1e-12, 1e-1)      # Ipopt's tolerance
# Constraint values: (lower, upper, unit); beyond them a value is a typo, not a design.
CONSTRAINT_RANGES = {"normal_force.min": (0.0, 1e5, "N"), "friction.mu": (0.0, 10.0, ""),
                     "clearance.min": (0.0, 10.0, "m"), "wheel_gap.min": (0.0, 10.0, "m"),
                     "transmission.min_deg": (0.0, 89.9, "deg"),
                     "spring_stroke.min": (0.0, 100.0, "m"), "spring_stroke.max": (0.0, 100.0, "m"),
                     "envelope.length": (0.0, 1e3, "m"), "envelope.height": (0.0, 1e3, "m"),
                     "rates.factor": (0.0, 1e3, "")}


@dataclass(frozen=True)
class Study:
    """A resolved study (paths absolute, defaults filled in)."""

    name: str
    source: str
    rover_path: Path
    terrain_path: Path
    weights: dict[str, float]
    speed: float
    nodes: int
    verify_factor: int
    variables: tuple[DesignVariable, ...]
    limits: Limits
    tol: float
    max_iter: int
    route_margin: float
    backoff: float = 0.02
    raw: dict = field(default_factory=dict, compare=False)
    #: A course (``terrains:``): every scenario's route in one NLP; empty for one terrain.
    scenarios: tuple = ()
    aggregate: str = "sum"
    #: A free speed profile (None: the constant ``speed``).
    profile: FreeSpeed | None = None
    #: ``solver.compile``: the NLP's callbacks as compiled C (True, False or 'auto', see
    #: :class:`~rover_opt.design.nlp.DesignProblem`); the numbers are the same either way.
    compile: bool | str = "auto"

    def resolved(self) -> dict:
        out = copy.deepcopy(self.raw)
        out.update({"name": self.name, "rover": str(self.rover_path),
                    "terrain": str(self.terrain_path), "objective": dict(self.weights),
                    "speed": self.profile.resolved() if self.profile else self.speed,
                    "nodes": self.nodes, "verify_factor": self.verify_factor,
                    "route_margin": self.route_margin,
                    "solver": {"tol": self.tol, "max_iter": self.max_iter,
                               "backoff": self.backoff, "compile": self.compile}})
        out["design"] = {v.name: {"initial": v.initial, "lower": v.lower, "upper": v.upper,
                                  "free": v.free} for v in self.variables}
        if self.scenarios:
            out.pop("terrain", None)
            out["terrains"] = [sc.resolved() for sc in self.scenarios]
            out["aggregate"] = self.aggregate
        out.pop("quick", None)
        return out


def load_study(path: str | Path, quick: bool = False) -> tuple[Study, RoverDescription, Terrain]:
    """Parse and validate a study file (and the rover and terrain it names).

    Besides keys and types: integers (``nodes``, ``verify_factor``, ``solver.max_iter`` and
    their ``quick`` values) must be integers within the limits of this module, the design
    must have a free variable, a free variable that a physical quantity is written with must
    have a lower bound > 0, the rover must be possible at the initial values, and the route
    (the default one widened by ``route_margin``) must pass
    :func:`~rover_opt.ground.terrain.check_route`. The ``quick`` section is checked even
    when not used.

    Raises
    ------
    ConfigError
        Naming the study file (or the rover or terrain file at fault) and the dotted key.
    """
    from rover_opt.core.config import brief, integer, label
    from rover_opt.ground.terrain import check_route
    from rover_opt.rover.description import (
        MAX_MAGNITUDE,
        MAX_SPEED,
        MIN_SPEED,
        check_parameter_values,
    )
    from rover_opt.rover.kinematics import Kinematics

    path = Path(path)
    src = str(path)
    d = mapping(src, "<top>", read_yaml(path))
    keys(src, "", d, STUDY_KEYS, ("rover", "objective", "design"))
    name = label(src, "name", d.get("name", path.stem))
    if "description" in d and not isinstance(d["description"], str):
        raise ConfigError(src, "description", "must be a text")
    study_dir = path.resolve().parent

    def file_key(k: str, v: Any = None) -> Path:
        v = d[k] if v is None else v
        if not isinstance(v, str) or not v.strip() or "\0" in v:
            raise ConfigError(src, k, f"must be the path of a {k} file, got {brief(v)}")
        try:
            p = (study_dir / v).resolve()
        except (OSError, RuntimeError) as e:  # RuntimeError: a symlink loop (Python < 3.13)
            raise ConfigError(src, k, f"cannot be resolved ({e})") from None
        if not p.is_file():
            raise ConfigError(src, k, f"{'no such file' if not p.exists() else 'not a file'}: {p}")
        return p

    rover_path = file_key("rover")
    rover = load_rover(rover_path)
    if d.get("terrains") is not None and d.get("terrain") is not None:
        raise ConfigError(src, "terrains", "give terrain (one) or terrains (a course), not both")
    if "aggregate" in d and d.get("terrains") is None:
        raise ConfigError(src, "aggregate", "goes with terrains (a course of several)")
    terrain_path = file_key("terrain") if d.get("terrain") is not None else REFERENCE_TERRAIN
    if d.get("terrains") is None:
        terrain = load_terrain(terrain_path)

    obj = d["objective"]
    if isinstance(obj, str):
        obj = {obj: 1.0}
    obj = mapping(src, "objective", obj)
    weights = {}
    for k, w in obj.items():
        if k not in OBJECTIVES:
            raise ConfigError(src, f"objective.{k}",
                              f"unknown objective; allowed: {', '.join(OBJECTIVES)}")
        weights[k] = number(src, f"objective.{k}", w, nonneg=True, hi=MAX_WEIGHT)
    if not any(w > 0 for w in weights.values()):
        raise ConfigError(src, "objective", "needs at least one positive weight")

    # The speed before the design: a study with a free profile needs no free parameter.
    speed, profile = parse_speed(src, d.get("speed"), rover.drive.speed, rover.drive.top_speed,
                                 MIN_SPEED, MAX_SPEED)
    des = mapping(src, "design", d["design"])
    physical = rover.physical_parameters
    variables = []
    for vname, spec in des.items():
        key = f"design.{vname}"
        if vname not in rover.parameters:
            raise ConfigError(src, key, f"not a parameter of rover '{rover.name}'; parameters: "
                              + ", ".join(rover.parameters))
        spec = mapping(src, key, spec if spec is not None else {})
        keys(src, key, spec, {"lower", "upper", "initial", "free"})
        init = number(src, key + ".initial", spec.get("initial", rover.parameters[vname]))
        lo = number(src, key + ".lower", spec["lower"], lo=-MAX_MAGNITUDE, hi=MAX_MAGNITUDE) \
            if "lower" in spec else -math.inf
        hi = number(src, key + ".upper", spec["upper"], lo=-MAX_MAGNITUDE, hi=MAX_MAGNITUDE) \
            if "upper" in spec else math.inf
        free = spec.get("free", True)
        if not isinstance(free, bool):
            raise ConfigError(src, key + ".free", "must be true or false")
        if lo > hi:
            raise ConfigError(src, key + ".lower", f"lower bound {lo:g} is above upper {hi:g}")
        if free and not (lo <= init <= hi):
            raise ConfigError(src, key + ".initial", f"{init:g} is outside [{lo:g}, {hi:g}]")
        if free and lo <= 0 and (vname in rover.positive or vname in physical):
            why = f"{vname} is used as {physical[vname]}" if vname in physical \
                else f"{vname} is listed under positive in the rover"
            raise ConfigError(src, key + ".lower", f"{why} and must stay > 0; give a lower "
                              f"bound > 0, got {lo:g}")
        variables.append(DesignVariable(vname, init, lo, hi, free))
    if not any(v.free for v in variables) and profile is None:
        raise ConfigError(src, "design", "needs at least one free parameter (a mapping of "
                          "parameter names to {lower, upper}) or a free speed profile; nothing "
                          "to optimize")
    initial = dict(rover.parameters)
    initial.update({v.name: v.initial for v in variables})
    check_parameter_values(rover, initial, src, param_key=lambda n: f"design.{n}.initial",
                           expr_key=lambda k: "design")

    cons = mapping(src, "constraints", d.get("constraints", {}) or {})
    # Defaults: μ and N_min from the rover's ground, the rest Limits' own; a constraint named
    # without a value keeps its default, `off: true` (or null/false) disables it.
    base = Limits.for_rover(rover)
    lim: dict[str, Any] = {}
    for cname, spec in cons.items():
        key = f"constraints.{cname}"
        if cname not in CONSTRAINTS:
            raise ConfigError(src, key, "unknown constraint; allowed: "
                              + ", ".join(sorted(CONSTRAINTS)))
        if spec is None or spec is False:
            spec = {"off": True}
        spec = mapping(src, key, spec)
        keys(src, key, spec, CONSTRAINTS[cname] | {"off"})
        for flag in ("off", "enabled"):
            if flag in spec and not isinstance(spec[flag], bool):
                raise ConfigError(src, f"{key}.{flag}", f"must be true or false, got "
                                  f"{brief(spec[flag])}")
        off = spec.get("off", False)

        def val(k: str, field: str, positive: bool = False, _spec=spec, _key=key,
                _c=cname) -> Any:
            """The value given for ``k``, else the default of Limits.``field``."""
            if k not in _spec:
                return getattr(base, field)
            low, high, unit = CONSTRAINT_RANGES[f"{_c}.{k}"]
            return number(src, f"{_key}.{k}", _spec[k], positive=positive, nonneg=not positive,
                          lo=None if positive else low, hi=high, unit=unit)

        if cname == "normal_force":
            lim["N_min"] = val("min", "N_min")
        elif cname == "friction":
            lim["mu"] = val("mu", "mu", True)
        elif cname == "motor":
            lim["motor"] = spec.get("enabled", True) and not off
        elif cname == "clearance":
            lim["clearance"] = None if off else val("min", "clearance")
        elif cname == "wheel_gap":
            lim["wheel_gap"] = None if off else val("min", "wheel_gap")
        elif cname == "transmission":
            lim["transmission_deg"] = None if off else val("min_deg", "transmission_deg")
            if lim["transmission_deg"] is not None and lim["transmission_deg"] >= 90:
                raise ConfigError(src, key + ".min_deg", "must be below 90")
        elif cname == "spring_stroke":
            lim["spring_min"], lim["spring_max"] = (None, None) if off else (
                val("min", "spring_min"), val("max", "spring_max"))
            if None not in (lim["spring_min"], lim["spring_max"]) and \
                    lim["spring_min"] > lim["spring_max"]:
                raise ConfigError(src, key + ".min", f"must be <= {key}.max "
                                  f"({lim['spring_max']:g} m), got {lim['spring_min']:g}")
        elif cname == "rates":
            lim["rate_factor"] = None if off else val("factor", "rate_factor", True)
        elif cname == "envelope":
            lim["max_length"], lim["max_height"] = (None, None) if off else (
                val("length", "max_length", True), val("height", "max_height", True))
    lim["torques"] = choice(src, "torques", d.get("torques", "optimal"), TORQUE_MODES,
                            "the torque modes")
    limits = dataclasses.replace(base, **lim)

    def grid(prefix: str, section: dict, nodes_default: int, vf_default: int) -> tuple[int, int]:
        n = integer(src, f"{prefix}nodes", section.get("nodes", nodes_default), MIN_NODES,
                    MAX_NODES)
        f = integer(src, f"{prefix}verify_factor", section.get("verify_factor", vf_default),
                    MIN_VERIFY_FACTOR, MAX_VERIFY_FACTOR)
        if n * f > MAX_VERIFY_STATES:
            raise ConfigError(src, f"{prefix}verify_factor", f"nodes x verify_factor = {n} x {f} "
                              f"= {n * f} verification states; at most {MAX_VERIFY_STATES}")
        return n, f

    solver = mapping(src, "solver", d.get("solver", {}) or {})
    keys(src, "solver", solver, {"tol", "max_iter", "backoff", "compile"})
    compile_ = solver.get("compile", "auto")
    if not (isinstance(compile_, bool) or compile_ == "auto"):  # 1 == True: not a switch
        raise ConfigError(src, "solver.compile", f"must be true, false or auto, not "
                          f"{compile_!r}")
    backoff = number(src, "solver.backoff", solver.get("backoff", 0.02), nonneg=True)
    if backoff >= 0.5:
        raise ConfigError(src, "solver.backoff", "must be below 0.5 (a fraction of each limit)")
    tol = number(src, "solver.tol", solver.get("tol", 1e-6), lo=TOL_RANGE[0], hi=TOL_RANGE[1])
    max_iter = integer(src, "solver.max_iter", solver.get("max_iter", 500), 1, MAX_SOLVER_ITER)
    nodes, vf = grid("", d, 100, 10)
    q = mapping(src, "quick", d.get("quick", {}) or {})
    keys(src, "quick", q, {"nodes", "tol", "verify_factor", "max_iter", "backoff"})
    q_backoff = number(src, "quick.backoff", q.get("backoff", backoff), nonneg=True)
    if q_backoff >= 0.5:
        raise ConfigError(src, "quick.backoff", "must be below 0.5 (a fraction of each limit)")
    q_nodes, q_vf = grid("quick.", q, 30, vf)
    q_tol = number(src, "quick.tol", q.get("tol", 1e-5), lo=TOL_RANGE[0], hi=TOL_RANGE[1])
    q_max_iter = integer(src, "quick.max_iter", q.get("max_iter", max_iter), 1, MAX_SOLVER_ITER)
    if quick:
        backoff, nodes, tol, vf, max_iter = q_backoff, q_nodes, q_tol, q_vf, q_max_iter
    if profile is not None:  # with the back-off used, and with quick's (checked even unused)
        for f, key in ((backoff, "solver.backoff"), (q_backoff, "quick.backoff")):
            _check_profile_band(src, profile, f, key=None, backoff_key=key)
    if profile is not None and d.get("terrains") is not None:
        raise ConfigError(src, "speed.profile", "a free speed profile is for one terrain; a "
                          "course (terrains) crosses each at a constant speed")
    if "traversal_time" in weights and (profile is None or profile.target_time(1.0) is not None):
        raise ConfigError(src, "objective.traversal_time", "needs a free speed whose time is "
                          "free: speed: {profile: free, max: U} without mean or time")
    margin = number(src, "route_margin", d.get("route_margin", 0.15), nonneg=True,
                    hi=MAX_ROUTE_MARGIN, unit="m")

    scenarios: tuple = ()
    aggregate = "sum"
    if d.get("terrains") is not None:
        from rover_opt.design.nlp.course import AGGREGATES
        from rover_opt.design.scenario import parse_scenarios

        scenarios = parse_scenarios(src, d["terrains"], study_dir, rover, variables, file_key)
        aggregate = choice(src, "aggregate", d.get("aggregate", "sum"), AGGREGATES,
                           "the aggregates")
        terrain, terrain_path = scenarios[0].terrain, scenarios[0].terrain_path
    # The route as prepare() derives it, checked while the error can still name the input.
    for sc_rover, sc_terrain, sc_path in ([(sc.rover(rover), sc.terrain, sc.terrain_path)
                                           for sc in scenarios] or
                                          [(rover, terrain, terrain_path)]):
        vals = {**sc_rover.parameters, **{v.name: v.initial for v in variables}}
        th0 = np.array([vals[n] for n in rover.parameter_names], dtype=float)
        kin = Kinematics(sc_rover, sc_terrain)
        listed_r = [v for v in variables if v.name == rover.wheel_radius
                    and (v.free or v.initial != sc_rover.parameters[rover.wheel_radius])]
        if profile is not None and any(v.free for v in listed_r):
            raise ConfigError(src, f"design.{rover.wheel_radius}", "the wheel radius cannot be "
                              "free with a free speed profile: the profile's acceleration bound "
                              "and its mean speed use the wheel-centre path of the initial "
                              "radius; fix the radius or the speed")
        if listed_r and not kin.on_offset_path:
            raise ConfigError(src, f"design.{rover.wheel_radius}", "the wheel radius cannot be "
                              f"free (or other than the rover's) on {sc_terrain.name}: a wheel "
                              "cannot follow that ground everywhere, and the wheel-centre path "
                              "(the envelope of the wheel circle) is computed for the rover's "
                              "radius; drop it from the design, change it in the rover file, or "
                              "use a terrain of bumps a wheel follows")
        lo, hi = kin.route(th0)
        check_route(sc_terrain, (lo - margin, hi + margin), th0[
            rover.parameter_names.index(rover.wheel_radius)], str(sc_path))
        if profile is not None:
            length = _path_length(kin, th0, (lo - margin, hi + margin))
            if length / profile.min > MAX_PROFILE_TIME:
                raise ConfigError(src, "speed.min", f"{profile.min:g} m/s may take up to "
                                  f"{length / profile.min:.4g} s over the {length:.3g} m route; "
                                  f"at most {MAX_PROFILE_TIME:g} s (the forward run that verifies "
                                  "a profile integrates it in time)")
            if profile.time is not None:
                # The time says a mean speed over this route: it must fit the backed-off band.
                _check_profile_band(src, profile, backoff, length / profile.time,
                                    f"{profile.time:g} s over the {length:.3g} m route is a mean "
                                    f"of {length / profile.time:.3g} m/s,", "speed.time")

    study = Study(name, src, rover_path, Path(terrain_path), weights,
                  speed, nodes, vf, tuple(variables), limits, tol, max_iter, margin, backoff, d,
                  scenarios, aggregate, profile, compile_)
    return study, rover, terrain


def _check_profile_band(src: str, prof: FreeSpeed, backoff: float, mean: float | None = None,
                        what: str | None = None, key: str | None = "speed.mean",
                        backoff_key: str = "solver.backoff") -> None:
    """Refuse a free profile whose band [min·(1 + f), max·(1 − f)] (the NLP's, with the
    back-off f) is empty or does not hold its mean speed."""
    lo, hi = prof.min * (1 + backoff), prof.max * (1 - backoff)
    band = (f"[{lo:.4g}, {hi:.4g}] m/s (speed.min and speed.max with the {backoff:g} of "
            f"{backoff_key} the NLP uses)")
    if lo > hi:
        raise ConfigError(src, "speed.min", f"{prof.min:g} m/s is within the back-off of "
                          f"speed.max ({prof.max:g} m/s): the band {band} is empty")
    mean = prof.mean if key == "speed.mean" or key is None else mean
    if mean is not None and not lo <= mean <= hi:
        raise ConfigError(src, key or "speed.mean",
                          f"{what or f'{mean:g} m/s is'} outside {band}")


def _path_length(kin: Any, theta: np.ndarray, span: tuple[float, float], n: int = 401) -> float:
    """Length of the reference wheel centre's path over ``span``, m: ∫ ρ ds."""
    xs = np.linspace(span[0], span[1], n)
    return float(np.trapezoid(1.0 / kin.path_g_s(xs, theta), xs))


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
    summary: dict
    folder: Path | None = None
    runs: StudyRuns | None = field(default=None, repr=False)
    #: A course's re-runs: scenario name → StudyRuns (None for one terrain).
    course: dict | None = field(default=None, repr=False)


def design_description(rover: RoverDescription, model: RoverModel, theta: np.ndarray,
                       c_flat: np.ndarray) -> dict:
    """The optimized rover as a YAML mapping that loads back as a config: new parameter
    values and rest-pose guesses taken from an assembled pose on flat ground."""
    out = rover.with_parameters(**dict(zip(rover.parameter_names, map(float, theta),
                                           strict=True))).to_dict()
    nw = model.nw
    ref = model.kin.ref
    x0 = rover.wheels[ref].x_guess
    out["angles"] = {a: float(c_flat[nw + i]) for i, a in enumerate(rover.angles)}
    for j, w in enumerate(out["wheels"]):
        w["x_guess"] = float(c_flat[j] - c_flat[ref] + x0)
    return out


@dataclass
class Prepared:
    """A study's model, initial parameters, route and built NLP."""

    study: Study
    model: RoverModel
    theta0: np.ndarray
    span: tuple[float, float]
    xs: np.ndarray
    problem: DesignProblem


def study_route(study: Study, rover: RoverDescription, terrain: Terrain
                ) -> tuple[RoverModel, np.ndarray, tuple[float, float]]:
    """The model, the initial parameters and the study's route: the default route of the
    initial design widened by ``route_margin`` (m), checked for length and followability."""
    from rover_opt.ground.terrain import check_route

    model = RoverModel(rover, terrain)
    th0 = model.theta0.copy()
    names = rover.parameter_names
    for v in study.variables:
        th0[names.index(v.name)] = v.initial
    lo, hi = model.kin.route(th0)
    span = (lo - study.route_margin, hi + study.route_margin)
    check_route(terrain, span, model.param(rover.wheel_radius, th0), str(study.terrain_path))
    return model, th0, span


def prepare(study: Study, rover: RoverDescription, terrain: Terrain,
            compiled: bool | None = None) -> Prepared:
    """Build the model, the route (:func:`study_route`) and the NLP with back-off limits
    (``compiled``: the NLP's callbacks compiled or not, instead of ``solver.compile``)."""
    model, th0, span = study_route(study, rover, terrain)
    xs = np.linspace(span[0], span[1], study.nodes)
    weight = float(model.cg(c=model.kin.assemble(xs[0], th0), theta=th0)["mass"]) * GRAVITY
    nlp_limits = study.limits.tightened(study.backoff, weight / model.nw)
    if study.profile is not None:
        # A profile is followed by the speed loop, which needs torque to correct with: planned
        # at the motors' braking limit on a descent, a small overspeed lowers that limit and
        # the rover runs away (seen on the reference CEDRA without this margin).
        nlp_limits = dataclasses.replace(nlp_limits, motor_share=1 - MOTOR_MARGIN)
    problem = DesignProblem(model, list(study.variables), xs, study.speed, nlp_limits,
                            study.profile.tightened(study.backoff) if study.profile else None,
                            compiled=study.compile if compiled is None else compiled)
    return Prepared(study, model, th0, span, xs, problem)


def study_fingerprint(study: Study, rover: RoverDescription, terrain: Terrain) -> str:
    """A hash of what a study computes: its resolved settings and the content (not the
    paths) of its rover and terrain. Two studies with the same fingerprint give the same
    results; a sweep's store and its workers' caches are keyed by it."""
    res = study.resolved()
    for k in ("rover", "terrain", "name", "description", "constraints"):
        res.pop(k, None)
    res["solver"].pop("compile", None)  # compiled or not, the same numbers
    res["limits"] = dataclasses.asdict(study.limits)  # as resolved, however written
    desc = rover.to_dict()
    for k in ("name", "description"):
        desc.pop(k, None)
    def content(t: Terrain) -> dict:
        return {"features": [dataclasses.asdict(f) for f in t.features], "route": t.route,
                "profile": dataclasses.asdict(t.profile) if t.profile is not None else None,
                "smoothing": t.smoothing}

    ter: Any = content(terrain)
    if study.scenarios:
        res.pop("terrains", None)
        ter = [{**sc.resolved(), "file": None, "terrain": content(sc.terrain)}
               for sc in study.scenarios]
    blob = json.dumps({"study": res, "rover": desc, "terrain": ter, "version": __version__},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def verify(prep: Prepared, res: DesignResult, progress: bool = False):
    """Re-run an NLP result through the simulator on the study's fine grid.

    Returns (metrics, per-state table or None, route or None); a design the simulator cannot
    assemble along the route is a failed verification, not an exception.
    """
    st, model = prep.study, prep.model
    try:
        m, df, rt = evaluate_design(model, res.theta, st.speed, prep.span,
                                    st.nodes * st.verify_factor, st.limits,
                                    checks=prep.problem.checks, c0=res.solution.C[0],
                                    progress=progress,
                                    profile=res.solution.profile if st.profile else None)
    except RoverOptError as e:
        return Metrics(*([math.nan] * len(METRIC_NAMES)), feasible=False,
                       violations=[f"re-run failed: {e}"]), None, None
    if st.profile is not None:
        # The profile's own limits, between the nodes too; and can the rover follow it?
        bad = st.profile.violations(df["x_ref"].to_numpy(), df["u"].to_numpy(),
                                    df["udot"].to_numpy(), model.kin.position_name)
        log.info("[%s] forward run: the speed loop tracking the profile", st.name)
        try:
            m.tracking = track_profile(model, res.theta, res.solution.profile, df, rt.C[0],
                                       progress=progress)
        except RoverOptError as e:  # the re-run stands; the profile is not shown drivable
            bad.append(f"forward run failed: {e}")
        else:
            if not m.tracking["within_tolerance"]:
                bad.append(f"forward run: the speed loop does not follow the profile (largest "
                           f"error {m.tracking['max_speed_error_m_s'] * 1e3:.3g} mm/s > "
                           f"{TRACKING_TOL * 1e3:g} mm/s"
                           + ("" if m.tracking["reached_end"] else "; stopped short") + ")")
        m.violations += bad
        m.feasible = m.feasible and not bad
    return m, df, rt


def classify(res: Any, verified: bool) -> str:
    """'optimal' only for Solve_Succeeded (``res``: a design or course result) confirmed by the
    re-run (``verified``: every limit met on the fine grid)."""
    if res.success and verified:
        return "optimal"
    if res.success:
        return "optimal_at_nodes_violated_between"
    if res.status == "Infeasible_Problem_Detected":
        return "infeasible"
    return "not_converged"


def reasons(status: str, summary: dict) -> list[str]:
    """Why a study is not optimal, for a one-line report: the binding constraints of an
    unconverged solve, the re-run's violations otherwise, and always the solver's status."""
    why = summary["binding_constraints"] if status in ("infeasible", "not_converged") \
        else summary["verification_violations"]
    return [f"Ipopt: {summary['solver_status']}"] + list(why[:5])


class IpoptProgress:
    """A progress bar of Ipopt's iterations (objective and constraint violation shown)."""

    def __init__(self, max_iter: int, label: str, enabled: bool):
        self.bar = Progress(max_iter, label, enabled=enabled, unit="iter")

    def __call__(self, it: int, f: float, viol: float) -> None:
        self.bar.note(f"objective {f:.5g}, violation {viol:.1e}")
        self.bar(it + 1)

    def close(self) -> None:
        self.bar.close()


def run_study(path: str | Path, out: str | Path | None = None, force: bool = False,
              quick: bool = False, progress: bool = True) -> StudyResult:
    """Load, solve, verify and write a study.

    Parameters
    ----------
    path : str or Path
        The study file.
    out : str or Path, optional
        The run folder (default ``runs/<study name>``).
    force : bool
        Replace an existing run folder (it is refused otherwise, before any work).
    quick : bool
        The study's ``quick`` settings (coarser, for CI).
    progress : bool
        Progress bars on stderr; messages go to the ``rover_opt`` logger either way.

    Returns
    -------
    StudyResult
        ``status`` is 'optimal' only when Ipopt reports Solve_Succeeded and the simulator's
        re-run on the fine grid finds every limit met.

    Raises
    ------
    ConfigError, RunFolderExists
        Bad input, or a run folder that may not be replaced; nothing is computed.
    KeyboardInterrupt
        Ctrl-C: stops within an Ipopt iteration; no folder is written.
    """
    study, rover, terrain = load_study(path, quick)
    final = Path(out) if out is not None else Path("runs") / study.name
    owner = RunOwner("study", study.name, study_fingerprint(study, rover, terrain))
    # Staged from the start: a folder that may not (or cannot) be written is refused before
    # the work, and an interrupted run leaves nothing behind.
    with staged_folder(final, owner, force) as tmp:
        result = _solve_and_verify(study, rover, terrain, progress)
        write_study_folder(tmp, study, rover, result)
    result.folder = final
    log.info("[%s] %s; wrote %s/", study.name, result.status, final)
    return result


def _solve(tag: str, problem: Any, study: Study, progress: bool) -> Any:
    """Ipopt on a study's NLP (one route or a course) with its progress bar, logged."""
    bar = IpoptProgress(study.max_iter, "Ipopt", progress)
    try:
        res = problem.solve(study.weights, tol=study.tol, max_iter=study.max_iter, monitor=bar)
    finally:
        bar.close()
    log.info("%s Ipopt: %s after %d iterations, %.1f s", tag, res.status,
             res.stats["iterations"], res.stats["solve_seconds"])
    return res


def _solve_and_verify(study: Study, rover: RoverDescription, terrain: Terrain,
                      progress: bool) -> StudyResult:
    """Build and solve the NLP, re-run both designs through the simulator, and summarize."""
    from rover_opt.analysis.traverse import path_summary

    if study.scenarios:
        return _solve_and_verify_course(study, rover, progress)
    tag = f"[{study.name}]"
    t0 = time.perf_counter()
    log.info("%s building the NLP: %d design variables, %d nodes", tag,
             sum(v.free for v in study.variables), study.nodes)
    prep = prepare(study, rover, terrain)
    model, th0, span, problem = prep.model, prep.theta0, prep.span, prep.problem
    log.info("%s solving with Ipopt: %d variables, %d constraints (built in %.1f s)", tag,
             problem.n_variables, problem.rows.size, problem.build_seconds)
    res = _solve(tag, problem, study, progress)
    n_fine = study.nodes * study.verify_factor
    log.info("%s verifying both designs with the simulator on %d states", tag, n_fine)
    m_init, df_init, rt_init = evaluate_design(model, th0, problem.speed, span, n_fine,
                                               study.limits, checks=problem.checks,
                                               c0=problem.warm.C[0], progress=progress)
    m_opt, df_opt, rt_opt = verify(prep, res, progress)
    status = classify(res, m_opt.feasible)
    summary = {
        "study": study.name, "status": status, "solver_status": res.status,
        "objective": res.cost, "objective_weights": study.weights,
        "solve_seconds": res.stats["solve_seconds"], "build_seconds": res.stats["build_seconds"],
        "wall_seconds": time.perf_counter() - t0, "iterations": res.stats["iterations"],
        "n_variables": res.stats["n_variables"], "n_constraints": res.stats["n_constraints"],
        "compiled_callbacks": res.stats.get("compiled_callbacks"),
        "nodes": study.nodes, "verification_states": n_fine,
        "path": path_summary(model),
        "initial": {k: getattr(m_init, k) for k in METRIC_NAMES},
        "optimized": {k: getattr(m_opt, k) for k in METRIC_NAMES},
        "nlp_objectives_at_nodes": res.objectives,
        "design": {v.name: res.design[v.name] for v in study.variables},
        "design_sensitivity": sensitivity_table(study, res),
        "binding_constraints": res.binding,
        "verification_violations": m_opt.violations[:50],
        "initial_violations": m_init.violations[:20],
        "traversal_time_s": m_opt.traversal_time_s,
    }
    runs = StudyRuns(model, th0, (rt_init, df_init), (rt_opt, df_opt))
    if study.profile is not None:
        summary["speed_profile"] = _free_speed_summary(prep, res, m_opt, df_opt, runs, progress)
        summary["wall_seconds"] = time.perf_counter() - t0
    return StudyResult(status, status == "optimal", res, m_init, m_opt, summary, runs=runs)


#: The share of the motors' torque–speed limit a free profile leaves to the speed loop.
MOTOR_MARGIN = 0.1


def _free_speed_summary(prep: Prepared, res: DesignResult, m_opt: Metrics,
                        df_opt: pd.DataFrame | None, runs: StudyRuns, progress: bool) -> dict:
    """A free profile's extras: the optimized design at the constant speed of the same
    traversal time (the baseline the profile must beat), and a forward run in which the
    rover's speed loop tracks the profile (fed forward with the re-run's QP torques), as the
    re-run measured it."""

    st, model = prep.study, prep.model
    out: dict[str, Any] = {"settings": st.profile.resolved(),
                           "nlp_traversal_time_s": res.objectives["traversal_time"],
                           "target_time_s": prep.problem.target_time}
    if df_opt is None:
        return out
    T = m_opt.traversal_time_s
    if prep.problem.target_time is not None:
        # The NLP integrates the time at its nodes, the re-run on the fine grid.
        out["time_error_pct"] = 100 * (T / prep.problem.target_time - 1)
    rt = runs.optimized[0]
    length = float(rt.sigma[-1] - rt.sigma[0])
    u_c = length / T
    log.info("[%s] the optimized design at the constant speed of the same time (%.4g m/s)",
             st.name, u_c)
    m_c, df_c, _ = evaluate_design(model, res.theta, u_c, prep.span, len(df_opt), st.limits,
                                   checks=prep.problem.checks, route=rt, progress=progress)
    out["constant_speed_m_s"] = u_c
    out["constant_speed_same_time"] = {k: getattr(m_c, k) for k in METRIC_NAMES}
    out["constant_speed_violations"] = m_c.violations[:20]
    out["speed_min_m_s"], out["speed_max_m_s"] = float(df_opt["u"].min()), float(df_opt["u"].max())
    out["accel_max_m_s2"] = float(np.abs(df_opt["udot"]).max())
    runs.baseline = (u_c, df_c)
    if m_opt.tracking is not None:
        out["tracking"] = {k: v for k, v in m_opt.tracking.items() if k != "series"}
        runs.forward = m_opt.tracking["series"]
    return out


def _solve_and_verify_course(study: Study, rover: RoverDescription,
                             progress: bool) -> StudyResult:
    """A course: every scenario's NLP in one (:class:`~rover_opt.design.nlp.course.CourseProblem`)
    with one design, then each route's re-run of both designs."""
    from rover_opt.analysis.traverse import path_summary
    from rover_opt.design.nlp.course import CourseProblem
    from rover_opt.design.scenario import worst_over

    tag = f"[{study.name}]"
    t0 = time.perf_counter()
    log.info("%s building the course NLP: %d scenarios, %d design variables, %d nodes each",
             tag, len(study.scenarios), sum(v.free for v in study.variables), study.nodes)
    preps: dict[str, Prepared] = {}
    for sc in study.scenarios:
        st = dataclasses.replace(study, limits=sc.limits(study.limits),
                                 terrain_path=sc.terrain_path, scenarios=())
        preps[sc.name] = prepare(st, sc.rover(rover), sc.terrain)
    course = CourseProblem({k: p.problem for k, p in preps.items()},
                           {sc.name: sc.weight for sc in study.scenarios}, study.aggregate)
    log.info("%s solving with Ipopt: %d variables, %d constraints", tag, course.n_variables,
             course.n_g)
    res = _solve(tag, course, study, progress)
    n_fine = study.nodes * study.verify_factor
    per: dict[str, dict] = {}
    runs: dict[str, StudyRuns] = {}
    viol: list[str] = []
    feasible = True
    for sc in study.scenarios:
        prep, r = preps[sc.name], res.results[sc.name]
        log.info("%s verifying both designs on %s (%d states)", tag, sc.name, n_fine)
        m_init, df_init, rt_init = evaluate_design(
            prep.model, prep.theta0, study.speed, prep.span, n_fine, prep.study.limits,
            checks=prep.problem.checks, c0=prep.problem.warm.C[0], progress=progress)
        m_opt, df_opt, rt_opt = verify(prep, r, progress)
        feasible &= m_opt.feasible
        viol += [f"{sc.name}: {v}" for v in m_opt.violations[:20]]
        per[sc.name] = {"weight": sc.weight, "overrides": {**sc.parameters, **sc.ground},
                        "terrain": str(sc.terrain_path), "path": path_summary(prep.model),
                        "initial": {k: getattr(m_init, k) for k in METRIC_NAMES},
                        "optimized": {k: getattr(m_opt, k) for k in METRIC_NAMES},
                        "nlp_objectives_at_nodes": r.objectives,
                        "verification_violations": m_opt.violations[:20]}
        runs[sc.name] = StudyRuns(prep.model, prep.theta0, (rt_init, df_init), (rt_opt, df_opt),
                                  r.theta)
    status = classify(res, feasible)
    first = res.results[study.scenarios[0].name]
    summary = {
        "study": study.name, "status": status, "solver_status": res.status,
        "objective": res.cost, "objective_weights": study.weights,
        "aggregate": study.aggregate, "scenario_objectives": res.scenario_costs,
        "solve_seconds": res.stats["solve_seconds"], "build_seconds": res.stats["build_seconds"],
        "wall_seconds": time.perf_counter() - t0, "iterations": res.stats["iterations"],
        "n_variables": res.stats["n_variables"], "n_constraints": res.stats["n_constraints"],
        "compiled_callbacks": res.stats.get("compiled_callbacks"),
        "nodes": study.nodes, "verification_states": n_fine,
        # The course's figure of merit per metric: the worst scenario.
        "initial": worst_over({k: v["initial"] for k, v in per.items()}),
        "optimized": worst_over({k: v["optimized"] for k, v in per.items()}),
        "per_terrain": per,
        "design": {v.name: res.design[v.name] for v in study.variables},
        "design_sensitivity": None,
        "binding_constraints": [f"{k}: {b}" for k, r in res.results.items() for b in r.binding],
        "verification_violations": viol[:50],
    }
    out = StudyResult(status, status == "optimal", first, None, None, summary,
                      runs=runs[study.scenarios[0].name])
    out.course = runs
    return out


def sensitivity_table(study: Study, res: DesignResult) -> dict:
    """The design sensitivities for summary.json: per free parameter ∂J/∂θ (in the
    objective's unit per unit of the parameter), the relative sensitivity (∂J/∂θ)·θ/J and
    whether the parameter sits at a bound (only there is the sensitivity nonzero)."""
    single = len([w for w in study.weights.values() if w > 0]) == 1
    obj = next(k for k, w in study.weights.items() if w > 0) if single else None
    J = res.objectives[obj] if single else res.cost
    unit = {"energy": "J", "peak_torque": "N·m", "cg_straightness": "m",
            "traversal_time": "s"}.get(obj, "1")
    out = {"objective": obj or "weighted sum (normalized)", "unit": f"{unit} per unit of the "
           "parameter", "parameters": {}}
    for v in study.variables:
        if not v.free:
            continue
        g = res.design_gradient.get(v.name, 0.0)
        val = res.design[v.name]
        side = v.bound_at(val)
        at = f"{side} bound" if side else "interior"
        out["parameters"][v.name] = {"d_objective": g, "relative": g * val / J if J else 0.0,
                                     "value": val, "at": at}
    return out


def write_study_folder(folder: Path, study: Study, rover: RoverDescription,
                       result: StudyResult) -> None:
    """Everything a study writes: study.yaml, design.yaml, metrics.csv, series_*.csv, the
    figures and summary.json (last: its presence means the folder is complete)."""
    from rover_opt.plots.report import sensitivity_figure, study_figures

    res, summary, runs = result.design, result.summary, result.runs
    model, th0 = runs.model, runs.theta0
    (rt_init, df_init), (rt_opt, df_opt) = runs.initial, runs.optimized
    (folder / "study.yaml").write_text(yaml.safe_dump(study.resolved(), sort_keys=False))
    if study.scenarios:
        _write_course(folder, study, rover, result)
        return
    if df_opt is not None:
        desc = design_description(rover, model, res.theta, rt_opt.C[0])
        header = (f"# Optimized by rover-opt study {study.source} ({summary['status']}); loads "
                  "back as a rover config.\n")
        (folder / "design.yaml").write_text(header + yaml.safe_dump(desc, sort_keys=False))
    metrics = pd.DataFrame([{"design": "initial", **summary["initial"]},
                            {"design": "optimized", **summary["optimized"]}])
    metrics.to_csv(folder / "metrics.csv", index=False)
    df_init.to_csv(folder / "series_initial.csv", index=False)
    if df_opt is not None:
        df_opt.to_csv(folder / "series_optimized.csv", index=False)
        study_figures(model, (th0, rt_init.C, df_init), (res.theta, rt_opt.C, df_opt), folder,
                      study.name)
        if study.profile is not None:
            from rover_opt.plots.report import speed_profile_figure

            if runs.baseline is not None:
                runs.baseline[1].to_csv(folder / "series_constant_speed.csv", index=False)
            if runs.forward is not None:
                runs.forward.to_csv(folder / "series_forward.csv", index=False)
            speed_profile_figure(model, res.theta, rt_opt.C, df_opt, runs.baseline, runs.forward,
                                 folder / "speed_profile.png",
                                 f"{study.name}: speed along the route "
                                 f"({summary['traversal_time_s']:.2f} s)")
    sensitivity_figure(summary["design_sensitivity"], folder / "sensitivity.png",
                       f"{study.name}: design sensitivities at the optimum")
    (folder / "summary.json").write_text(json.dumps(strict_json(summary), indent=2,
                                                    default=_json, allow_nan=False))


def _write_course(folder: Path, study: Study, rover: RoverDescription,
                  result: StudyResult) -> None:
    """A course's files: design.yaml (the base rover with the shared design), metrics.csv (a
    row per scenario and design, and the course's worst), and per scenario its series and
    figures in terrains/<name>/; summary.json last."""
    from rover_opt.plots.report import study_figures

    summary, course = result.summary, result.course
    design = summary["design"]
    first = course[study.scenarios[0].name]
    rt_opt = first.optimized[0]
    if rt_opt is not None:
        th = np.array([{**rover.parameters, **design}[n] for n in rover.parameter_names], float)
        desc = design_description(rover, first.model, th, rt_opt.C[0])
        header = (f"# Optimized by rover-opt study {study.source} ({summary['status']}) over "
                  f"{len(study.scenarios)} terrains; loads back as a rover config.\n")
        (folder / "design.yaml").write_text(header + yaml.safe_dump(desc, sort_keys=False))
    rows = []
    for name, v in summary["per_terrain"].items():
        for d in ("initial", "optimized"):
            rows.append({"terrain": name, "design": d, **v[d]})
    for d in ("initial", "optimized"):
        rows.append({"terrain": "worst", "design": d, **summary[d]})
    pd.DataFrame(rows).to_csv(folder / "metrics.csv", index=False)
    for name, runs in course.items():
        sub = folder / "terrains" / name
        sub.mkdir(parents=True)
        (rt_i, df_i), (rt_o, df_o) = runs.initial, runs.optimized
        df_i.to_csv(sub / "series_initial.csv", index=False)
        if df_o is not None:
            df_o.to_csv(sub / "series_optimized.csv", index=False)
            study_figures(runs.model, (runs.theta0, rt_i.C, df_i), (runs.theta, rt_o.C, df_o), sub,
                          f"{study.name} on {name}")
    (folder / "summary.json").write_text(json.dumps(strict_json(summary), indent=2,
                                                    default=_json, allow_nan=False))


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


def check_study(path: str | Path, quick: bool = False) -> dict:
    """Check a study file without building its NLP.

    Loads and validates the study, its rover and terrain (:func:`load_study`), builds the
    model, derives the route as :func:`prepare` does (the default route widened by
    ``route_margin``), checks it (length, followability) and assembles the initial design at
    its start.

    Returns
    -------
    dict
        ``name``, ``rover``, ``terrain``, ``free`` (number of free design variables), ``nodes``
        and ``route`` ((start, end), m).

    Raises
    ------
    ConfigError
        For any bad input (naming the file at fault).
    AssemblyError
        If the initial design cannot be assembled at the route start; it names the study when
        the study changes initial values, else the rover file.
    """
    from rover_opt.core.errors import AssemblyError

    study, rover, terrain = load_study(path, quick)
    model, th0, span = study_route(study, rover, terrain)
    try:
        model.kin.assemble(span[0], th0)
    except AssemblyError as e:
        if any(v.initial != rover.parameters[v.name] for v in study.variables):
            raise AssemblyError(e.loop, e.x_ref, e.detail + "; the study's initial design",
                                source=study.source, ref_name=e.ref_name) from None
        raise
    return {"name": study.name, "rover": rover.name, "terrain": terrain.name,
            "free": sum(v.free for v in study.variables), "nodes": study.nodes,
            "route": (float(span[0]), float(span[1]))}


def check_rover(path: str | Path, terrain_path: str | Path | None = None) -> dict:
    """Check a rover file on a terrain (default: the package's reference bump).

    Loads both, builds the model, checks the default route (length, followability) and
    assembles the rover at the route start.

    Returns
    -------
    dict
        ``name``, ``wheels``, ``parameters`` (counts), ``terrain`` and ``route`` ((start, end),
        m).

    Raises
    ------
    ConfigError, AssemblyError
        Naming the file at fault.
    """
    model = RoverModel.from_files(path, terrain_path)
    rover, route = model.rover, model.kin.route(model.theta0)
    model.kin.assemble(route[0], model.theta0)
    return {"name": rover.name, "wheels": rover.n_wheels, "parameters": len(rover.parameters),
            "terrain": model.terrain.name, "route": (float(route[0]), float(route[1]))}


def check_terrain(path: str | Path, rover_path: str | Path) -> dict:
    """Check a terrain file with a rover: :func:`check_rover` on it, plus ``features`` (the
    number of features) in the result."""
    info = check_rover(rover_path, path)
    return {"name": info["terrain"], "rover": info["name"],
            "features": len(load_terrain(path).features), "route": info["route"]}
