"""Rover descriptions: bodies, joints, wheels, loops, springs and motors as data.

A rover is a description, not code. Points are written in the frame of the body that
carries them, ``[base, angle, [dx, dy]]`` meaning ``base + Λ(angle)·[dx, dy]``, with
offsets given as expressions of named parameters. The root wheel's centre lies on its
offset path; every other wheel centre and every ``loops`` entry is a closure equation.
The machinery in :mod:`rover_opt.kinematics` and :mod:`rover_opt.dynamics` reads only this.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .expr import names_in
from .validate import keys, mapping, number, read_yaml

TOP_KEYS = {"name", "description", "parameters", "positive", "angles", "root", "reference_wheel",
            "wheel", "wheels", "points", "loops", "bodies", "springs", "motors", "ground",
            "drive", "links", "checks"}
REQUIRED = ("parameters", "angles", "root", "reference_wheel", "wheel", "wheels", "points",
            "bodies", "motors", "ground", "drive")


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
    """Geometric features the design study constrains (DESIGN.md §6).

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


# ---- parsing ---------------------------------------------------------------------------------

def _expr(src: str, key: str, v: Any, params: dict) -> str | float:
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ConfigError(src, key, f"must be a number or an expression of parameters, got {v!r}")
    if isinstance(v, (int, float)):
        return number(src, key, v)
    try:
        used = names_in(v)
    except SyntaxError:
        raise ConfigError(src, key, f"'{v}' is not a valid expression") from None
    unknown = sorted(used - set(params) - {"pi"})
    if unknown:
        raise ConfigError(src, key, f"unknown parameter {unknown[0]!r} in '{v}'")
    return v


def rover_from_dict(data: Any, source: str = "<dict>") -> RoverDescription:
    """Validate a rover mapping and build a :class:`RoverDescription`.

    Raises
    ------
    ConfigError
        Naming the file and the dotted key, for unknown or missing keys, non-numbers, NaN,
        non-positive values of parameters listed under ``positive``, and dangling references.
    """
    src = source
    d = mapping(src, "<top>", data)
    keys(src, "", d, TOP_KEYS, REQUIRED)

    params_raw = mapping(src, "parameters", d["parameters"])
    params = {str(k): number(src, f"parameters.{k}", v) for k, v in params_raw.items()}
    positive = tuple(d.get("positive", []) or [])
    for name in positive:
        if name not in params:
            raise ConfigError(src, "positive", f"{name!r} is not a parameter")
        if params[name] <= 0:
            raise ConfigError(src, f"parameters.{name}", f"must be > 0, got {params[name]:g}")

    angles_raw = mapping(src, "angles", d["angles"])
    angles = {str(k): number(src, f"angles.{k}", v) for k, v in angles_raw.items()}
    for a in angles:
        if a in params:
            raise ConfigError(src, f"angles.{a}", "name clashes with a parameter")

    wheel = mapping(src, "wheel", d["wheel"])
    keys(src, "wheel", wheel, {"radius", "mass", "inertia"}, ("radius", "mass", "inertia"))
    if wheel["radius"] not in params:
        raise ConfigError(src, "wheel.radius", "must name a parameter (e.g. r)")
    wmass = _expr(src, "wheel.mass", wheel["mass"], params)
    winertia = _expr(src, "wheel.inertia", wheel["inertia"], params)

    if not isinstance(d["wheels"], list) or len(d["wheels"]) < 2:
        raise ConfigError(src, "wheels", "must be a list of at least two wheels")
    wheels = []
    for i, w in enumerate(d["wheels"]):
        key = f"wheels[{i}]"
        w = mapping(src, key, w)
        keys(src, key, w, {"name", "centre", "carrier", "count", "x_guess"},
              ("name", "centre", "carrier"))
        if w["carrier"] not in angles:
            raise ConfigError(src, key + ".carrier", f"{w['carrier']!r} is not one of angles")
        count = w.get("count", 1)
        if not isinstance(count, int) or isinstance(count, bool) or count < 1:
            raise ConfigError(src, key + ".count", f"must be a positive integer, got {count!r}")
        wheels.append(Wheel(str(w["name"]), str(w["centre"]), str(w["carrier"]), count,
                            number(src, key + ".x_guess", w.get("x_guess", 0.0))))
    names = [w.name for w in wheels]
    if len(set(names)) != len(names):
        raise ConfigError(src, "wheels", "wheel names must be unique")
    for k in ("root", "reference_wheel"):
        if d[k] not in names:
            raise ConfigError(src, k, f"{d[k]!r} is not a wheel; wheels: {', '.join(names)}")
    root_centre = wheels[names.index(d["root"])].centre

    pts_raw = mapping(src, "points", d["points"])
    points: dict[str, PointDef] = {}
    for name, p in pts_raw.items():
        key = f"points.{name}"
        if name == root_centre:
            raise ConfigError(src, key, "the root wheel's centre lies on its path; do not "
                              "define it")
        if isinstance(p, dict):
            keys(src, key, p, {"mid"}, ("mid",))
            m = p["mid"]
            if not (isinstance(m, list) and len(m) == 2):
                raise ConfigError(src, key + ".mid", "must be a list of two point names")
            points[name] = PointDef(mid=(str(m[0]), str(m[1])))
            continue
        if not (isinstance(p, list) and len(p) == 3 and isinstance(p[2], list) and len(p[2]) == 2):
            raise ConfigError(src, key, "must be [base, angle, [dx, dy]] or {mid: [a, b]}")
        base, ang, off = p
        if ang is not None and ang not in angles:
            raise ConfigError(src, key, f"angle {ang!r} is not one of angles")
        points[name] = PointDef(base=str(base), angle=ang,
                                offset=(_expr(src, key + "[2][0]", off[0], params),
                                        _expr(src, key + "[2][1]", off[1], params)))
    known = set(points) | {root_centre}
    for name, p in points.items():
        refs = p.mid if p.mid else (p.base,)
        for r in refs:
            if r not in known:
                raise ConfigError(src, f"points.{name}", f"refers to unknown point {r!r}")
    _check_acyclic(src, points, root_centre)

    def point_ref(key: str, name: Any) -> str:
        if name not in known:
            raise ConfigError(src, key, f"unknown point {name!r}")
        return str(name)

    for i, w in enumerate(wheels):
        if w.name != d["root"]:
            point_ref(f"wheels[{i}].centre", w.centre)

    loops_raw = mapping(src, "loops", d.get("loops", {}) or {})
    loops = {}
    for name, pair in loops_raw.items():
        if not (isinstance(pair, list) and len(pair) == 2):
            raise ConfigError(src, f"loops.{name}", "must be a list of two points that coincide")
        loops[str(name)] = tuple(point_ref(f"loops.{name}", p) for p in pair)

    bodies_raw = mapping(src, "bodies", d["bodies"])
    bodies = []
    for name, b in bodies_raw.items():
        key = f"bodies.{name}"
        b = mapping(src, key, b)
        keys(src, key, b, {"angle", "mass", "inertia", "com"}, ("angle", "mass", "inertia", "com"))
        if b["angle"] not in angles:
            raise ConfigError(src, key + ".angle", f"{b['angle']!r} is not one of angles")
        bodies.append(Body(str(name), b["angle"], _expr(src, key + ".mass", b["mass"], params),
                           _expr(src, key + ".inertia", b["inertia"], params),
                           point_ref(key + ".com", b["com"])))

    springs = []
    for i, s in enumerate(d.get("springs", []) or []):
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
    motors = Motors(*(number(src, f"motors.{k}", mo[k], positive=True)
                      for k in ("stall_torque", "no_load_speed", "loss_coefficient")))
    gr = mapping(src, "ground", d["ground"])
    keys(src, "ground", gr, {"mu", "N_min"}, ("mu",))
    ground = Ground(number(src, "ground.mu", gr["mu"], positive=True),
                    number(src, "ground.N_min", gr.get("N_min", 0.0), nonneg=True))
    dr = mapping(src, "drive", d["drive"])
    keys(src, "drive", dr, {"speed", "top_speed", "kp", "ki"}, ("speed", "top_speed"))
    speeds = (number(src, f"drive.{k}", dr[k], positive=True) for k in ("speed", "top_speed"))
    drive = Drive(*speeds,
                  kp=number(src, "drive.kp", dr.get("kp", 3.0), positive=True),
                  ki=number(src, "drive.ki", dr.get("ki", 6.0), nonneg=True))

    links = []
    for i, ln in enumerate(d.get("links", []) or []):
        if not isinstance(ln, list) or len(ln) < 2:
            raise ConfigError(src, f"links[{i}]", "must be a list of at least two points")
        links.append(tuple(point_ref(f"links[{i}]", p) for p in ln))

    ch = mapping(src, "checks", d.get("checks", {}) or {})
    keys(src, "checks", ch, {"same_track", "clearance_points", "transmission"})
    pairs = []
    for i, pr in enumerate(ch.get("same_track", []) or []):
        if not (isinstance(pr, list) and len(pr) == 2 and all(w in names for w in pr)):
            raise ConfigError(src, f"checks.same_track[{i}]", "must be two wheel names")
        pairs.append((str(pr[0]), str(pr[1])))
    clear = tuple(point_ref(f"checks.clearance_points[{i}]", p)
                  for i, p in enumerate(ch.get("clearance_points", []) or []))
    trans = []
    for i, tr in enumerate(ch.get("transmission", []) or []):
        if not (isinstance(tr, list) and len(tr) == 3):
            raise ConfigError(src, f"checks.transmission[{i}]", "must be [a, joint, b]")
        trans.append(tuple(point_ref(f"checks.transmission[{i}]", p) for p in tr))
    checks = Checks(tuple(pairs), clear, tuple(trans))

    n_unknown = len(wheels) - 1 + len(angles)
    n_eq = 2 * (len(wheels) - 1) + 2 * len(loops)
    if n_eq != n_unknown:
        raise ConfigError(src, "loops", f"{n_eq} closure equations for {n_unknown} unknown "
                          "coordinates: a one-degree-of-freedom rover needs them equal")

    return RoverDescription(
        name=str(d.get("name", "rover")), parameters=params, positive=positive, angles=angles,
        root=str(d["root"]), reference_wheel=str(d["reference_wheel"]),
        wheel_radius=str(wheel["radius"]), wheel_mass=wmass, wheel_inertia=winertia,
        wheels=tuple(wheels), points=points, loops=loops, bodies=tuple(bodies),
        springs=tuple(springs), motors=motors, ground=ground, drive=drive, links=tuple(links),
        checks=checks, source=src, raw=copy.deepcopy(d))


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
