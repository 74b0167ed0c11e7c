"""A study's specification: the YAML keys with their limits and defaults, :class:`Study` (a
study resolved) and :func:`load_study`, which reads and checks a study file with its rover and
terrain; :func:`~rover_opt.design.study.fingerprint.study_fingerprint` hashes what a study
computes."""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rover_opt.core.config import (
    brief,
    choice,
    expect_kind,
    integer,
    keys,
    label,
    mapping,
    number,
    optional_mapping,
    read_yaml,
)
from rover_opt.core.errors import ConfigError
from rover_opt.design.ensemble import parse_aggregate, parse_ground_class
from rover_opt.design.limits import Limits
from rover_opt.design.nlp import OBJECTIVES, DesignVariable
from rover_opt.design.nlp.soil_rows import SOIL_OBJECTIVES
from rover_opt.design.scenario import check_floor, parse_scenarios
from rover_opt.design.speed import FreeSpeed, parse_speed
from rover_opt.design.study.costs_check import check_costs
from rover_opt.design.study.soil import check_soil_course, check_soil_study
from rover_opt.ground.terrain import REFERENCE_TERRAIN, Terrain, check_route
from rover_opt.ground.terrain_file import load_terrain
from rover_opt.rover.description import (
    MAX_MAGNITUDE,
    MAX_SPEED,
    MIN_SPEED,
    RoverDescription,
)
from rover_opt.rover.kinematics import Kinematics
from rover_opt.rover.parameter_values import check_parameter_values
from rover_opt.rover.rover_file import load_rover

CONSTRAINTS = {
    "normal_force": {"min"},
    "friction": {"mu"},
    "motor": {"enabled"},
    "clearance": {"min"},
    "wheel_gap": {"min"},
    "transmission": {"min_deg"},
    "spring_stroke": {"min", "max"},
    "spring_part": {"share"},
    "mass": {"max"},
    "structure": {"safety_factor"},
    "envelope": {"length", "height"},
    "rates": {"factor"},
    "stability": {"side_slope_deg", "side_slope_locked_deg"},
}
STUDY_KEYS = {"name", "description", "rover", "terrain", "objective", "speed", "nodes",
              "verify_factor", "design", "constraints", "solver", "quick", "route_margin",
              "torques", "terrains", "aggregate", "ground_class"}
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
                     "spring_part.share": (0.0, 1.0, ""), "mass.max": (0.0, 1e6, "kg"),
                     "structure.safety_factor": (1.0, 100.0, ""),
                     "envelope.length": (0.0, 1e3, "m"), "envelope.height": (0.0, 1e3, "m"),
                     "rates.factor": (0.0, 1e3, ""),
                     "stability.side_slope_deg": (0.0, 89.0, "deg"),
                     "stability.side_slope_locked_deg": (0.0, 89.0, "deg")}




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
    #: A course (``terrains:``, or the training profiles of ``ground_class:``): every
    #: scenario's route in one NLP; empty for one terrain.
    scenarios: tuple = ()
    aggregate: str = "sum"
    #: A free speed profile (None: the constant ``speed``).
    profile: FreeSpeed | None = None
    #: ``solver.compile``: the NLP's callbacks as compiled C (True, False or 'auto', see
    #: :class:`~rover_opt.design.nlp.DesignProblem`); the numbers are the same either way.
    compile: bool | str = "auto"
    #: ``aggregate: {cvar: α}``: the tail fraction α.
    alpha: float | None = None
    #: ``ground_class:`` (:class:`~rover_opt.design.ensemble.GroundClass`), or None.
    ground_class: Any = None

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
            out["aggregate"] = {"cvar": self.alpha} if self.alpha is not None else self.aggregate
        if self.ground_class is not None:
            out.pop("terrains", None)
            out["ground_class"] = self.ground_class.resolved()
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

    path = Path(path)
    src = str(path)
    d = mapping(src, "<top>", read_yaml(path))
    expect_kind(src, d, "study")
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
    grounds_given = [k for k in ("terrain", "terrains", "ground_class") if d.get(k) is not None]
    if len(grounds_given) > 1:
        raise ConfigError(src, grounds_given[1], "give terrain (one), terrains (a course) or "
                          "ground_class (seeded profiles of a class), not "
                          + " and ".join(grounds_given))
    several = d.get("terrains") is not None or d.get("ground_class") is not None
    if "aggregate" in d and not several:
        raise ConfigError(src, "aggregate", "goes with terrains (a course of several) or "
                          "ground_class")
    terrain_path = file_key("terrain") if d.get("terrain") is not None else REFERENCE_TERRAIN
    if not several:  # in wheel radii: the rover file's (docs/model.md §2)
        terrain = load_terrain(terrain_path, rover.parameters[rover.wheel_radius])

    obj = d["objective"]
    if isinstance(obj, str):
        obj = {obj: 1.0}
    obj = mapping(src, "objective", obj)
    weights = {}
    for k, w in obj.items():
        if k not in OBJECTIVES + SOIL_OBJECTIVES:
            raise ConfigError(src, f"objective.{k}", "unknown objective; allowed: "
                              f"{', '.join(OBJECTIVES + SOIL_OBJECTIVES)}")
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
    # Every expression that must stay positive (masses, tube walls, spring parts) at each
    # free parameter's bounds, the others at their initial values: the NLP may go there, and
    # a design it returns must load back. (Along each axis, not every corner of the box.)
    for v in variables:
        if not v.free:
            continue
        for side, val in (("lower", v.lower), ("upper", v.upper)):
            at = {**initial, v.name: val}
            try:
                check_parameter_values(rover, at, src)
            except ConfigError as e:
                raise ConfigError(src, f"design.{v.name}.{side}", f"at {v.name} = {val:g} the "
                                  f"rover is impossible: {e.key}: {e.message}") from None

    cons = optional_mapping(src, "", d, "constraints")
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
        elif cname == "structure":
            lim["safety_factor"] = None if off else val("safety_factor", "safety_factor")
            if lim["safety_factor"] is None and not off:
                raise ConfigError(src, key + ".safety_factor", "give the safety factor on "
                                  "yield, e.g. 2.0 (>= 1)")
        elif cname == "mass":
            lim["max_mass"] = None if off else val("max", "max_mass", True)
        elif cname == "spring_part":
            lim["spring_part"] = None if off else val("share", "spring_part", True)
        elif cname == "rates":
            lim["rate_factor"] = None if off else val("factor", "rate_factor", True)
        elif cname == "stability":  # the suspension free, and locked (docs/model.md §19)
            for k in ("side_slope_deg", "side_slope_locked_deg"):
                lim[k] = None if off else val(k, k, True)
            if not off and lim["side_slope_deg"] is None and lim["side_slope_locked_deg"] is None:
                raise ConfigError(src, key, "give side_slope_deg (the suspension free) or "
                                  "side_slope_locked_deg, in degrees, e.g. 30")
            if not off and rover.three_d.track is None:
                raise ConfigError(src, key, f"the rover {rover.name!r} has no three_d.track "
                                  "(the left-right distance of its wheel pairs): the side "
                                  "slope needs it")
        elif cname == "envelope":
            lim["max_length"], lim["max_height"] = (None, None) if off else (
                val("length", "max_length", True), val("height", "max_height", True))
    lim["torques"] = choice(src, "torques", d.get("torques", "optimal"), TORQUE_MODES,
                            "the torque modes")
    limits = dataclasses.replace(base, **lim)
    check_costs(src, rover, limits, weights, variables, "spring_part" in cons)

    def grid(prefix: str, section: dict, nodes_default: int, vf_default: int) -> tuple[int, int]:
        n = integer(src, f"{prefix}nodes", section.get("nodes", nodes_default), MIN_NODES,
                    MAX_NODES)
        f = integer(src, f"{prefix}verify_factor", section.get("verify_factor", vf_default),
                    MIN_VERIFY_FACTOR, MAX_VERIFY_FACTOR)
        if n * f > MAX_VERIFY_STATES:
            raise ConfigError(src, f"{prefix}verify_factor", f"nodes x verify_factor = {n} x {f} "
                              f"= {n * f} verification states; at most {MAX_VERIFY_STATES}")
        return n, f

    solver = optional_mapping(src, "", d, "solver")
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
    q = optional_mapping(src, "", d, "quick")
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
    if profile is not None and several:
        raise ConfigError(src, "speed.profile", "a free speed profile is for one terrain; a "
                          "course (terrains) crosses each at a constant speed")
    if "traversal_time" in weights and (profile is None or profile.target_time(1.0) is not None):
        raise ConfigError(src, "objective.traversal_time", "needs a free speed whose time is "
                          "free: speed: {profile: free, max: U} without mean or time")
    margin = number(src, "route_margin", d.get("route_margin", 0.15), nonneg=True,
                    hi=MAX_ROUTE_MARGIN, unit="m")

    scenarios: tuple = ()
    aggregate, alpha, ground = "sum", None, None
    if several:
        if d.get("ground_class") is not None:
            ground = parse_ground_class(src, d["ground_class"], file_key,
                                        rover.parameters[rover.wheel_radius])
            scenarios = ground.scenarios()
        else:
            scenarios = parse_scenarios(src, d["terrains"], study_dir, rover, variables,
                                        file_key)
        aggregate, alpha = parse_aggregate(src, d.get("aggregate"), ground is not None)
        terrain, terrain_path = scenarios[0].terrain, scenarios[0].terrain_path
    # The route as prepare() derives it, checked while the error can still name the input.
    for i, (sc, sc_rover, sc_terrain, sc_path) in enumerate(
            [(sc, sc.rover(rover), sc.terrain, sc.terrain_path) for sc in scenarios] or
            [(None, rover, terrain, terrain_path)]):
        vals = {**sc_rover.parameters, **{v.name: v.initial for v in variables}}
        check_floor(src, d, rover, sc, i, limits, vals)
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
        if sc is not None:
            sc.assemble(kin, lo - margin, th0, src, i)
        if ground is not None:  # the wheels' contacts about the reference wheel's route
            off = [w.x_guess - rover.wheels[rover.ref_index].x_guess for w in rover.wheels]
            ground.check_crossed(lo - margin + min(off), hi + margin + max(off))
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

    grounds = [(sc.terrain, sc.terrain_path) for sc in scenarios] or [(terrain, terrain_path)]
    soft = any(t.soil is not None for t, _ in grounds)
    check_soil_course(src, [(sc.name, sc.terrain, sc.weight) for sc in scenarios]
                      or [(terrain.name, terrain, 1.0)], weights, aggregate,
                      "friction" in cons, bool(scenarios))
    for sc_terrain, sc_path in grounds:
        check_soil_study(src, rover, sc_terrain, str(sc_path), weights, limits, soft,
                         profile is not None)
    study = Study(name, src, rover_path, Path(terrain_path), weights,
                  speed, nodes, vf, tuple(variables), limits, tol, max_iter, margin, backoff, d,
                  scenarios, aggregate, profile, compile_, alpha, ground)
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
