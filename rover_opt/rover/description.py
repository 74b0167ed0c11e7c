"""Rover descriptions: bodies, joints, wheels, loops, springs and motors as data.

A rover is a description, not code. Points are written in the frame of the body that
carries them, ``[base, angle, [dx, dy]]`` meaning ``base + Λ(angle)·[dx, dy]``, with
offsets given as expressions of named parameters. The root wheel's centre lies on its
offset path; every other wheel centre and every ``loops`` entry is a closure equation.
The machinery in :mod:`rover_opt.rover.kinematics` and :mod:`rover_opt.rover.dynamics` reads
only this.
"""

from __future__ import annotations

import copy
import keyword
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from rover_opt.core.config import (
    brief,
    choice,
    integer,
    keys,
    label,
    mapping,
    number,
    read_yaml,
    sequence,
)
from rover_opt.core.errors import ConfigError
from rover_opt.core.expr import ExprError, names_in, value

TOP_KEYS = {"name", "description", "parameters", "positive", "angles", "root", "reference_wheel",
            "wheel", "wheels", "points", "loops", "bodies", "springs", "motors", "ground",
            "drive", "links", "checks", "three_d"}
REQUIRED = ("parameters", "angles", "root", "reference_wheel", "wheel", "wheels", "points",
            "bodies", "motors", "ground", "drive")

# Limits of a description: generous, but beyond them a value was mistyped (and would make the
# route, and every scan along it, absurdly long).
MIN_WHEEL_RADIUS = 1e-3   # m (a smaller one overflows the wheel rates E ~ 1/r)
MAX_WHEEL_RADIUS = 10.0   # m
MAX_X_GUESS = 20.0        # m, |x_guess| of any wheel
MAX_TRACK = 20.0          # m, three_d.track
MAX_SPEED = 100.0         # m/s: drive speed and top speed (and a study's speed)
MIN_SPEED = 1e-3          # m/s: slower, times (∝ 1/u) and energies explode
MAX_WHEELS = 20           # planar wheels
MAX_WHEEL_COUNT = 10      # physical wheels a planar wheel stands for
MAX_ENTRIES = 200         # entries of parameters, angles, points, loops, bodies, springs, links
# No parameter, offset, mass, stiffness, motor, ground or controller constant of a rover is
# larger in SI units; larger ones (1e300) overflow to NaN in the dynamics instead of failing.
MAX_MAGNITUDE = 1e6


@dataclass(frozen=True)
class PointDef:
    """``base + Λ(angle)·offset`` (angle None: a fixed world offset), or the midpoint of two."""

    base: str | None = None
    angle: str | None = None
    offset: tuple[str | float, str | float] = (0.0, 0.0)
    mid: tuple[str, str] | None = None


@dataclass(frozen=True)
class Wheel:
    """A planar wheel: centre point, carrier angle, physical wheels it stands for."""

    name: str
    centre: str
    carrier: str
    count: int = 1
    x_guess: float = 0.0


@dataclass(frozen=True)
class Body:
    """A massive rigid body (wheels are added separately)."""

    name: str
    angle: str
    mass: str | float
    inertia: str | float
    com: str


@dataclass(frozen=True)
class Spring:
    """A linear spring between two points: force k·(|R| − l0) along R = b − a."""

    name: str
    a: str
    b: str
    stiffness: str | float
    free_length: str | float


@dataclass(frozen=True)
class Motors:
    """Per physical wheel: stall torque (N·m), no-load speed (rad/s), copper-loss coefficient c
    (W/(N·m)²)."""

    stall_torque: float
    no_load_speed: float
    loss_coefficient: float


@dataclass(frozen=True)
class Ground:
    """Friction coefficient μ and the least normal force N_min (N)."""

    mu: float
    N_min: float = 0.0


@dataclass(frozen=True)
class Drive:
    """Drive speed u (m/s) of the reference wheel, top speed, and PI speed-controller gains."""

    speed: float
    top_speed: float
    kp: float = 3.0
    ki: float = 6.0


@dataclass(frozen=True)
class Checks:
    """Geometric features the design study constrains (docs/model.md §8.3).

    Attributes
    ----------
    same_track : pairs of wheel names that can collide (they share a track)
    clearance_points : body points that must stay above the ground
    transmission : (a, joint, b) triples: the angle at ``joint`` between the links to ``a``
        and ``b`` (a four-bar's transmission angle) must stay away from 0 and π
    """

    same_track: tuple[tuple[str, str], ...] = ()
    clearance_points: tuple[str, ...] = ()
    transmission: tuple[tuple[str, str, str], ...] = ()


@dataclass(frozen=True)
class ThreeD:
    """What the planar model leaves out and a 3D export needs (docs/model.md §13).

    Attributes
    ----------
    track : float or None
        Lateral distance between the left and right wheel of a pair, m (None: 0.8 × the
        larger of the ``x_guess`` spread and four wheel radii).
    differential : str or None
        A point of the root body: the root body is then one rocker per side pivoting there,
        and the body between them pitches at the mean of the two (the rocker-bogie's
        differential). None: the root body is one rigid body.
    """

    track: float | None = None
    differential: str | None = None


@dataclass(frozen=True)
class RoverDescription:
    """A planar rover. Build with :func:`load_rover` or :func:`rover_from_dict`.

    The coordinate vector used throughout is ``c = [x_1 … x_nw, angle_1 … angle_na]``:
    contact abscissas of the wheels in the order of ``wheels`` (m), then the body angles
    in the order of ``angles`` (rad). Wheel angles φ_j are eliminated by rolling.
    """

    name: str
    parameters: dict[str, float]
    positive: tuple[str, ...]
    angles: dict[str, float]
    root: str
    reference_wheel: str
    wheel_radius: str
    wheel_mass: str | float
    wheel_inertia: str | float
    wheels: tuple[Wheel, ...]
    points: dict[str, PointDef]
    loops: dict[str, tuple[str, str]]
    bodies: tuple[Body, ...]
    springs: tuple[Spring, ...]
    motors: Motors
    ground: Ground
    drive: Drive
    links: tuple[tuple[str, ...], ...] = ()
    checks: Checks = Checks()
    three_d: ThreeD = ThreeD()
    source: str = "<dict>"
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def n_wheels(self) -> int:
        return len(self.wheels)

    @property
    def wheel_names(self) -> list[str]:
        return [w.name for w in self.wheels]

    @property
    def coordinate_names(self) -> list[str]:
        return [f"x_{w.name}" for w in self.wheels] + list(self.angles)

    @property
    def ref_index(self) -> int:
        return self.wheel_names.index(self.reference_wheel)

    @property
    def root_index(self) -> int:
        return self.wheel_names.index(self.root)

    @property
    def counts(self) -> list[int]:
        return [w.count for w in self.wheels]

    @property
    def parameter_names(self) -> list[str]:
        return list(self.parameters)

    def with_parameters(self, **values: float) -> RoverDescription:
        """A copy with some parameter values changed (names must exist)."""
        for k in values:
            if k not in self.parameters:
                raise ConfigError(self.source, f"parameters.{k}", "not a parameter of this rover")
        params = dict(self.parameters)
        params.update({k: float(v) for k, v in values.items()})
        raw = copy.deepcopy(self.raw)
        if raw:
            raw["parameters"] = params
        return replace(self, parameters=params, raw=raw)

    def to_dict(self) -> dict:
        """The description as a YAML-ready mapping that :func:`rover_from_dict` loads back."""
        out = copy.deepcopy(self.raw)
        out["parameters"] = {k: float(v) for k, v in self.parameters.items()}
        return out

    @property
    def physical_parameters(self) -> dict[str, str]:
        """Parameters that a mass, inertia, spring stiffness or free length, or the wheel radius
        is written with directly (they must stay > 0): name → the first key using it."""
        out: dict[str, str] = {}
        for key, e, _ in physical_quantities(self):
            if isinstance(e, str) and e.strip() in self.parameters:
                out.setdefault(e.strip(), key)
        return out


def physical_quantities(rover: RoverDescription) -> list[tuple[str, str | float, str]]:
    """Every quantity of a description that must be > 0, as ``(key, expression, what)``.

    ``what`` names the quantity with its unit, e.g. ``"a mass, kg"``: the wheel radius (m),
    wheel and body masses (kg) and inertias (kg·m²), spring stiffness (N/m) and free length (m).
    """
    out: list[tuple[str, str | float, str]] = [
        ("wheel.radius", rover.wheel_radius, "the wheel radius, m"),
        ("wheel.mass", rover.wheel_mass, "a mass, kg"),
        ("wheel.inertia", rover.wheel_inertia, "an inertia, kg·m²")]
    for b in rover.bodies:
        out += [(f"bodies.{b.name}.mass", b.mass, "a mass, kg"),
                (f"bodies.{b.name}.inertia", b.inertia, "an inertia, kg·m²")]
    for i, sp in enumerate(rover.springs):
        out += [(f"springs[{i}].stiffness", sp.stiffness, "a spring stiffness, N/m"),
                (f"springs[{i}].free_length", sp.free_length, "a spring free length, m")]
    return out


def check_parameter_values(rover: RoverDescription, values: Mapping[str, float], source: str,
                           param_key: Callable[[str], str] | None = None,
                           expr_key: Callable[[str], str] | None = None) -> None:
    """Refuse parameter values at which a description is impossible.

    Every expression must have a finite real value; every physical quantity
    (:func:`physical_quantities`) must be > 0 whatever ``positive`` says; the wheel radius must
    be in [``MIN_WHEEL_RADIUS``, ``MAX_WHEEL_RADIUS``] m and every expression at most
    ``MAX_MAGNITUDE`` in size; parameters listed under ``positive`` must be > 0.

    Parameters
    ----------
    rover : RoverDescription
    values : mapping of str to float
        A value for every parameter (SI units).
    source : str
        The file to name in the error.
    param_key, expr_key : callable, optional
        Map a parameter name, or the key of an expression in the description, to the key
        reported (default ``parameters.<name>`` and the key itself).

    Raises
    ------
    ConfigError
    """
    pk = param_key or (lambda n: f"parameters.{n}")
    ek = expr_key or (lambda k: k)

    def fail(key: str, msg: str) -> ConfigError:
        rk = ek(key)
        return ConfigError(source, rk, msg if rk == key else f"{key}: {msg}")

    r = values[rover.wheel_radius]
    if not MIN_WHEEL_RADIUS <= r <= MAX_WHEEL_RADIUS:
        raise ConfigError(source, pk(rover.wheel_radius), f"must be in [{MIN_WHEEL_RADIUS:g}, "
                          f"{MAX_WHEEL_RADIUS:g}] m (the wheel radius), got {r:g}")
    for name, v in values.items():
        if abs(v) > MAX_MAGNITUDE:
            raise ConfigError(source, pk(name), f"must be in [-{MAX_MAGNITUDE:g}, "
                              f"{MAX_MAGNITUDE:g}], got {v:g}")
    for key, e, what in physical_quantities(rover)[1:]:
        v = _value(e, values, key, fail)
        if v > 0:
            continue
        name = e.strip() if isinstance(e, str) else None
        if name in values:
            raise ConfigError(source, pk(name), f"must be > 0 ({what}, used as {key}), got {v:g}")
        if name is None:
            raise fail(key, f"must be > 0 ({what}), got {v:g}")
        raise fail(key, f"must be > 0 ({what}); '{e}' = {v:g} at the parameter values")
    for name in rover.positive:
        if values[name] <= 0:
            raise ConfigError(source, pk(name), f"must be > 0 (listed under positive), got "
                              f"{values[name]:g}")
    for pname, p in rover.points.items():
        for i, e in enumerate(p.offset):
            _value(e, values, f"points.{pname}[2][{i}]", fail)


def _value(e: str | float, values: Mapping[str, float], key: str,
           fail: Callable[[str, str], ConfigError]) -> float:
    try:
        v = value(e, values)
    except ExprError as err:
        raise fail(key, str(err)) from None
    if abs(v) > MAX_MAGNITUDE:
        raise fail(key, f"must be in [-{MAX_MAGNITUDE:g}, {MAX_MAGNITUDE:g}]; '{e}' = {v:g} at "
                   "the parameter values")
    return v


# ---- parsing ---------------------------------------------------------------------------------

def _expr(src: str, key: str, v: Any, params: dict) -> str | float:
    """A number or a valid expression of the parameters (its value is checked later, by
    :func:`check_parameter_values`)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ConfigError(src, key, "must be a number or an expression of parameters, got "
                          + brief(v))
    if isinstance(v, (int, float)):
        return number(src, key, v, lo=-MAX_MAGNITUDE, hi=MAX_MAGNITUDE)
    try:
        used = names_in(v)
    except ExprError as e:
        raise ConfigError(src, key, str(e)) from None
    unknown = sorted(used - set(params) - {"pi"})
    if unknown:
        raise ConfigError(src, key, f"unknown parameter {unknown[0]!r} in '{v}'")
    return v


def _bounded(src: str, key: str, v: Any, unit: str = "") -> float:
    return number(src, key, v, lo=-MAX_MAGNITUDE, hi=MAX_MAGNITUDE, unit=unit)


def _parameter_name(src: str, key: str, name: str) -> str:
    # Expressions refer to parameters by name, so a name must be one they can spell.
    if not name.isidentifier() or keyword.iskeyword(name) or name == "pi":
        raise ConfigError(src, key, f"{brief(name)} is not a usable parameter name (letters, "
                          "digits and _, not starting with a digit; not pi or a Python keyword)")
    return name


def rover_from_dict(data: Any, source: str = "<dict>") -> RoverDescription:
    """Validate a rover mapping and build a :class:`RoverDescription`.

    Raises
    ------
    ConfigError
        Naming the file and the dotted key, for unknown or missing keys, non-numbers, NaN,
        values outside the limits (``MAX_*`` of this module), expressions that are not allowed
        or have no finite value, non-positive masses, inertias, spring stiffness and free
        length or wheel radius (:func:`check_parameter_values`), non-positive values of
        parameters listed under ``positive``, a top speed below the drive speed, and dangling
        references.
    """
    src = source
    d = mapping(src, "<top>", data)
    keys(src, "", d, TOP_KEYS, REQUIRED)
    name = label(src, "name", d.get("name", "rover"))
    if "description" in d and not isinstance(d["description"], str):
        raise ConfigError(src, "description", "must be a text")

    params_raw = mapping(src, "parameters", d["parameters"], MAX_ENTRIES)
    params = {_parameter_name(src, f"parameters.{k}", str(k)): number(src, f"parameters.{k}", v)
              for k, v in params_raw.items()}
    positive_raw = d.get("positive", []) or []
    if not isinstance(positive_raw, list):
        raise ConfigError(src, "positive", f"must be a list of parameter names, e.g. [l1, r], "
                          f"got {type(positive_raw).__name__}")
    positive = tuple(choice(src, f"positive[{i}]", n, params, "parameters")
                     for i, n in enumerate(positive_raw))

    angles_raw = mapping(src, "angles", d["angles"], MAX_ENTRIES)
    angles = {str(k): _bounded(src, f"angles.{k}", v, "rad") for k, v in angles_raw.items()}
    for a in angles:
        if a in params:
            raise ConfigError(src, f"angles.{a}", "name clashes with a parameter")

    wheel = mapping(src, "wheel", d["wheel"])
    keys(src, "wheel", wheel, {"radius", "mass", "inertia"}, ("radius", "mass", "inertia"))
    if not isinstance(wheel["radius"], str) or wheel["radius"] not in params:
        raise ConfigError(src, "wheel.radius", f"must name a parameter (e.g. r), got "
                          f"{brief(wheel['radius'])}")
    wmass = _expr(src, "wheel.mass", wheel["mass"], params)
    winertia = _expr(src, "wheel.inertia", wheel["inertia"], params)

    wheels_raw = d["wheels"]
    if not isinstance(wheels_raw, list) or len(wheels_raw) < 2:
        raise ConfigError(src, "wheels", "must be a list of at least two wheels")
    sequence(src, "wheels", wheels_raw, MAX_WHEELS)
    wheels = []
    for i, w in enumerate(wheels_raw):
        key = f"wheels[{i}]"
        w = mapping(src, key, w)
        keys(src, key, w, {"name", "centre", "carrier", "count", "x_guess"},
              ("name", "centre", "carrier"))
        carrier = choice(src, key + ".carrier", w["carrier"], angles, "angles")
        count = integer(src, key + ".count", w.get("count", 1), 1, MAX_WHEEL_COUNT)
        x_guess = number(src, key + ".x_guess", w.get("x_guess", 0.0), lo=-MAX_X_GUESS,
                         hi=MAX_X_GUESS, unit="m")
        wheels.append(Wheel(str(w["name"]), str(w["centre"]), carrier, count, x_guess))
    names = [w.name for w in wheels]
    if len(set(names)) != len(names):
        raise ConfigError(src, "wheels", "wheel names must be unique")
    for k in ("root", "reference_wheel"):
        if not isinstance(d[k], str) or d[k] not in names:
            raise ConfigError(src, k, f"{brief(d[k])} is not a wheel; wheels: {', '.join(names)}")
    root_centre = wheels[names.index(d["root"])].centre

    pts_raw = mapping(src, "points", d["points"], MAX_ENTRIES)
    points: dict[str, PointDef] = {}
    for pname, p in pts_raw.items():
        pname = str(pname)
        key = f"points.{pname}"
        if pname == root_centre:
            raise ConfigError(src, key, "the root wheel's centre lies on its path; do not "
                              "define it")
        if isinstance(p, dict):
            keys(src, key, p, {"mid"}, ("mid",))
            m = p["mid"]
            if not (isinstance(m, list) and len(m) == 2 and all(isinstance(x, str) for x in m)):
                raise ConfigError(src, key + ".mid", "must be a list of two point names")
            points[pname] = PointDef(mid=(m[0], m[1]))
            continue
        if not (isinstance(p, list) and len(p) == 3 and isinstance(p[2], list) and len(p[2]) == 2):
            raise ConfigError(src, key, "must be [base, angle, [dx, dy]] or {mid: [a, b]}")
        base, ang, off = p
        if not isinstance(base, str):
            raise ConfigError(src, key, f"base must be a point name, got {brief(base)}")
        if ang is not None and (not isinstance(ang, str) or ang not in angles):
            raise ConfigError(src, key, f"angle {brief(ang)} is not one of angles")
        points[pname] = PointDef(base=base, angle=ang,
                                 offset=(_expr(src, key + "[2][0]", off[0], params),
                                         _expr(src, key + "[2][1]", off[1], params)))
    known = set(points) | {root_centre}
    for pname, p in points.items():
        refs = p.mid if p.mid else (p.base,)
        for r in refs:
            if r not in known:
                raise ConfigError(src, f"points.{pname}", f"refers to unknown point {r!r}")
    _check_acyclic(src, points, root_centre)

    def point_ref(key: str, pname: Any) -> str:
        if not isinstance(pname, str) or pname not in known:
            raise ConfigError(src, key, f"unknown point {brief(pname)}")
        return pname

    for i, w in enumerate(wheels):
        if w.name != d["root"]:
            point_ref(f"wheels[{i}].centre", w.centre)

    loops_raw = mapping(src, "loops", d.get("loops", {}) or {}, MAX_ENTRIES)
    loops = {}
    for lname, pair in loops_raw.items():
        if not (isinstance(pair, list) and len(pair) == 2):
            raise ConfigError(src, f"loops.{lname}", "must be a list of two points that coincide")
        loops[str(lname)] = tuple(point_ref(f"loops.{lname}", p) for p in pair)

    bodies_raw = mapping(src, "bodies", d["bodies"], MAX_ENTRIES)
    bodies = []
    for bname, b in bodies_raw.items():
        key = f"bodies.{bname}"
        b = mapping(src, key, b)
        keys(src, key, b, {"angle", "mass", "inertia", "com"}, ("angle", "mass", "inertia", "com"))
        bodies.append(Body(str(bname), choice(src, key + ".angle", b["angle"], angles, "angles"),
                           _expr(src, key + ".mass", b["mass"], params),
                           _expr(src, key + ".inertia", b["inertia"], params),
                           point_ref(key + ".com", b["com"])))

    springs = []
    for i, s in enumerate(sequence(src, "springs", d.get("springs", []) or [], MAX_ENTRIES)):
        key = f"springs[{i}]"
        s = mapping(src, key, s)
        keys(src, key, s, {"name", "from", "to", "stiffness", "free_length"},
              ("from", "to", "stiffness", "free_length"))
        springs.append(Spring(str(s.get("name", f"spring{i}")), point_ref(key + ".from", s["from"]),
                              point_ref(key + ".to", s["to"]),
                              _expr(src, key + ".stiffness", s["stiffness"], params),
                              _expr(src, key + ".free_length", s["free_length"], params)))

    mo = mapping(src, "motors", d["motors"])
    keys(src, "motors", mo, {"stall_torque", "no_load_speed", "loss_coefficient"},
          ("stall_torque", "no_load_speed", "loss_coefficient"))
    motors = Motors(*(number(src, f"motors.{k}", mo[k], positive=True, hi=MAX_MAGNITUDE)
                      for k in ("stall_torque", "no_load_speed", "loss_coefficient")))
    gr = mapping(src, "ground", d["ground"])
    keys(src, "ground", gr, {"mu", "N_min"}, ("mu",))
    ground = Ground(number(src, "ground.mu", gr["mu"], positive=True, hi=MAX_MAGNITUDE),
                    number(src, "ground.N_min", gr.get("N_min", 0.0), nonneg=True,
                           hi=MAX_MAGNITUDE, unit="N"))
    dr = mapping(src, "drive", d["drive"])
    keys(src, "drive", dr, {"speed", "top_speed", "kp", "ki"}, ("speed", "top_speed"))
    speed, top = (number(src, f"drive.{k}", dr[k], lo=MIN_SPEED, hi=MAX_SPEED, unit="m/s")
                  for k in ("speed", "top_speed"))
    if top < speed:
        raise ConfigError(src, "drive.top_speed", f"must be >= drive.speed ({speed:g} m/s), got "
                          f"{top:g}")
    drive = Drive(speed, top,
                  kp=number(src, "drive.kp", dr.get("kp", 3.0), positive=True, hi=MAX_MAGNITUDE),
                  ki=number(src, "drive.ki", dr.get("ki", 6.0), nonneg=True, hi=MAX_MAGNITUDE))

    links = []
    for i, ln in enumerate(sequence(src, "links", d.get("links", []) or [], MAX_ENTRIES)):
        if not isinstance(ln, list) or len(ln) < 2:
            raise ConfigError(src, f"links[{i}]", "must be a list of at least two points")
        links.append(tuple(point_ref(f"links[{i}]", p) for p in ln))

    ch = mapping(src, "checks", d.get("checks", {}) or {})
    keys(src, "checks", ch, {"same_track", "clearance_points", "transmission"})
    pairs = []
    for i, pr in enumerate(sequence(src, "checks.same_track", ch.get("same_track", []) or [],
                                    MAX_ENTRIES)):
        if not (isinstance(pr, list) and len(pr) == 2
                and all(isinstance(w, str) and w in names for w in pr)):
            raise ConfigError(src, f"checks.same_track[{i}]", "must be two wheel names")
        pairs.append((pr[0], pr[1]))
    clear = tuple(point_ref(f"checks.clearance_points[{i}]", p) for i, p in enumerate(
        sequence(src, "checks.clearance_points", ch.get("clearance_points", []) or [],
                 MAX_ENTRIES)))
    trans = []
    for i, tr in enumerate(sequence(src, "checks.transmission", ch.get("transmission", []) or [],
                                    MAX_ENTRIES)):
        if not (isinstance(tr, list) and len(tr) == 3):
            raise ConfigError(src, f"checks.transmission[{i}]", "must be [a, joint, b]")
        trans.append(tuple(point_ref(f"checks.transmission[{i}]", p) for p in tr))
    checks = Checks(tuple(pairs), clear, tuple(trans))

    td = mapping(src, "three_d", d.get("three_d", {}) or {})
    keys(src, "three_d", td, {"track", "differential"})
    track = (number(src, "three_d.track", td["track"], lo=1e-3, hi=MAX_TRACK, unit="m")
             if "track" in td else None)
    diff = point_ref("three_d.differential", td["differential"]) if "differential" in td else None
    root_angle = wheels[names.index(d["root"])].carrier
    if diff is not None and diff != root_centre and points[diff].angle != root_angle:
        raise ConfigError(src, "three_d.differential", f"{diff} must be a point of the root body "
                          f"(angle {root_angle}), where the rockers pivot")
    three_d = ThreeD(track, diff)

    n_unknown = len(wheels) - 1 + len(angles)
    n_eq = 2 * (len(wheels) - 1) + 2 * len(loops)
    if n_eq != n_unknown:
        raise ConfigError(src, "loops", f"{n_eq} closure equations for {n_unknown} unknown "
                          "coordinates: a one-degree-of-freedom rover needs them equal")

    rover = RoverDescription(
        name=name, parameters=params, positive=positive, angles=angles,
        root=d["root"], reference_wheel=d["reference_wheel"],
        wheel_radius=wheel["radius"], wheel_mass=wmass, wheel_inertia=winertia,
        wheels=tuple(wheels), points=points, loops=loops, bodies=tuple(bodies),
        springs=tuple(springs), motors=motors, ground=ground, drive=drive, links=tuple(links),
        checks=checks, three_d=three_d, source=src, raw=copy.deepcopy(d))
    check_parameter_values(rover, params, src)
    return rover


def _check_acyclic(src: str, points: dict[str, PointDef], root: str) -> None:
    state: dict[str, int] = {}

    def visit(n: str) -> None:
        if n == root:
            return
        if state.get(n) == 1:
            raise ConfigError(src, f"points.{n}", "points refer to each other in a cycle")
        if state.get(n) == 2:
            return
        state[n] = 1
        p = points[n]
        for r in p.mid if p.mid else (p.base,):
            visit(r)
        state[n] = 2

    for n in points:
        visit(n)


def load_rover(path: str | Path) -> RoverDescription:
    """Load and validate a rover YAML file."""
    return rover_from_dict(read_yaml(path), str(path))
