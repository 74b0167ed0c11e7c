"""Rover files: the YAML description of a rover, checked key by key and read into a
:class:`~rover_opt.rover.description.RoverDescription` (docs/model.md §3).

Every value is bounded by the limits of a description (``MAX_*`` of
:mod:`rover_opt.rover.description`); a bad one, an unknown or missing key or a dangling
reference is a :class:`~rover_opt.core.errors.ConfigError` naming the file and the dotted key.
"""

from __future__ import annotations

import copy
import keyword
from pathlib import Path
from typing import Any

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
    sequence,
)
from rover_opt.core.errors import ConfigError
from rover_opt.core.expr import ExprError, names_in
from rover_opt.rover.description import (
    DEFAULT_MAX_SLIP,
    MAX_ENTRIES,
    MAX_MAGNITUDE,
    MAX_SPEED,
    MAX_TRACK,
    MAX_TYRE_DAMPING,
    MAX_TYRE_STIFFNESS,
    MAX_WHEEL_COUNT,
    MAX_WHEEL_RADIUS,
    MAX_WHEELS,
    MAX_X_GUESS,
    MIN_SPEED,
    MIN_TYRE_STIFFNESS,
    MIN_WHEEL_RADIUS,
    Battery,
    Body,
    Checks,
    Drive,
    Ground,
    Motors,
    PointDef,
    RoverDescription,
    Spring,
    SpringPart,
    ThreeD,
    Tyre,
    Wheel,
)
from rover_opt.rover.parameter_values import check_normal_floor, check_parameter_values
from rover_opt.rover.structure import with_structure

TOP_KEYS = {"name", "description", "parameters", "positive", "angles", "root", "reference_wheel",
            "wheel", "wheels", "points", "loops", "bodies", "springs", "motors", "ground",
            "drive", "links", "checks", "three_d", "battery", "structure"}
PART_KEYS = ("max_extension", "max_compression", "max_force")
REQUIRED = ("parameters", "angles", "root", "reference_wheel", "wheel", "wheels", "points",
            "bodies", "motors", "ground", "drive")


def _tyre(src: str, wheel: dict) -> Tyre | None:
    """The tyre's radial stiffness and damping (``wheel.stiffness``, ``wheel.damping``), given
    together or not at all (only the MuJoCo export reads them, docs/model.md §13.1)."""
    has = [k for k in ("stiffness", "damping") if k in wheel]
    if not has:
        return None
    if len(has) == 1:
        other = "damping" if has[0] == "stiffness" else "stiffness"
        raise ConfigError(src, f"wheel.{other}", f"must be given with wheel.{has[0]}: the "
                          "tyre is a spring and a damper (N/m and N·s/m)")
    k = number(src, "wheel.stiffness", wheel["stiffness"], lo=MIN_TYRE_STIFFNESS,
               hi=MAX_TYRE_STIFFNESS, unit="N/m")
    c = number(src, "wheel.damping", wheel["damping"], lo=0.0, hi=MAX_TYRE_DAMPING,
               unit="N·s/m")
    return Tyre(k, c)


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
        values outside the limits (``MAX_*`` of :mod:`rover_opt.rover.description`),
        expressions that are not allowed or have no finite value, non-positive masses,
        inertias, spring stiffness and free length or wheel radius
        (:func:`~rover_opt.rover.parameter_values.check_parameter_values`), non-positive values of
        parameters listed under ``positive``, a top speed below the drive speed, dangling
        references, and a bad ``structure`` block
        (:func:`~rover_opt.rover.structure.with_structure`).
    """
    src = source
    d = mapping(src, "<top>", data)
    expect_kind(src, d, "rover")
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
    keys(src, "wheel", wheel, {"radius", "mass", "inertia", "width", "grousers", "stiffness",
                               "damping"}, ("radius", "mass", "inertia"))
    if not isinstance(wheel["radius"], str) or wheel["radius"] not in params:
        raise ConfigError(src, "wheel.radius", f"must name a parameter (e.g. r), got "
                          f"{brief(wheel['radius'])}")
    wmass = _expr(src, "wheel.mass", wheel["mass"], params)
    winertia = _expr(src, "wheel.inertia", wheel["inertia"], params)
    # Only soft soil needs the rim's width and grousers (docs/model.md §18.2).
    wwidth = _expr(src, "wheel.width", wheel["width"], params) if "width" in wheel else None
    grousers = (0, 0.0)
    if wheel.get("grousers") is not None:
        gs = mapping(src, "wheel.grousers", wheel["grousers"])
        keys(src, "wheel.grousers", gs, {"count", "height"}, ("count", "height"))
        grousers = (integer(src, "wheel.grousers.count", gs["count"], lo=0, hi=1000),
                    _expr(src, "wheel.grousers.height", gs["height"], params))
    tyre = _tyre(src, wheel)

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
            raise ConfigError(src, key, f"{pname} is the centre of the root wheel "
                              f"{d['root']}: the anchor point, placed on its wheel's path, "
                              "that every other point is built from; do not define it, "
                              "write the other points from it")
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
                raise ConfigError(src, f"points.{pname}", f"refers to unknown point {r!r}; "
                                  f"points are built from the anchor point {root_centre} (the "
                                  f"root wheel {d['root']}'s centre) and from each other")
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
        keys(src, key, s, {"name", "from", "to", "stiffness", "free_length", "initial_tension",
                           "part"}, ("from", "to", "stiffness", "free_length"))
        pt = optional_mapping(src, key, s, "part")
        keys(src, key + ".part", pt, set(PART_KEYS))
        part = SpringPart(**{k: _expr(src, f"{key}.part.{k}", pt[k], params) if k in pt else None
                             for k in PART_KEYS})
        if s["from"] == s["to"]:
            raise ConfigError(src, key + ".to", f"must be another point than from "
                              f"({brief(s['from'])}): a spring needs two ends")
        springs.append(Spring(str(s.get("name", f"spring{i}")), point_ref(key + ".from", s["from"]),
                              point_ref(key + ".to", s["to"]),
                              _expr(src, key + ".stiffness", s["stiffness"], params),
                              _expr(src, key + ".free_length", s["free_length"], params),
                              _expr(src, key + ".initial_tension", s.get("initial_tension", 0.0),
                                    params), part))
    names_sp = [sp.name for sp in springs]
    if len(set(names_sp)) != len(names_sp):
        raise ConfigError(src, "springs", "spring names must be unique")

    mo = mapping(src, "motors", d["motors"])
    keys(src, "motors", mo, {"stall_torque", "no_load_speed", "loss_coefficient",
                             "friction_torque", "viscous_friction"},
          ("stall_torque", "no_load_speed", "loss_coefficient"))
    motors = Motors(*(number(src, f"motors.{k}", mo[k], positive=True, hi=MAX_MAGNITUDE)
                      for k in ("stall_torque", "no_load_speed", "loss_coefficient")),
                    friction_torque=number(src, "motors.friction_torque",
                                           mo.get("friction_torque", 0.0), nonneg=True,
                                           hi=MAX_MAGNITUDE, unit="N·m"),
                    viscous_friction=number(src, "motors.viscous_friction",
                                            mo.get("viscous_friction", 0.0), nonneg=True,
                                            hi=MAX_MAGNITUDE, unit="N·m·s/rad"))
    if motors.friction_torque >= motors.stall_torque:
        raise ConfigError(src, "motors.friction_torque", f"must be below the stall torque "
                          f"({motors.stall_torque:g} N·m): the gearbox would stall the motor, "
                          f"got {motors.friction_torque:g}")
    if motors.viscous_friction * motors.no_load_speed >= motors.stall_torque:
        raise ConfigError(src, "motors.viscous_friction", f"must be below stall_torque / "
                          f"no_load_speed ({motors.stall_torque / motors.no_load_speed:g} "
                          f"N·m·s/rad): at full speed it would take all the torque, got "
                          f"{motors.viscous_friction:g}")
    ba = optional_mapping(src, "", d, "battery")
    keys(src, "battery", ba, {"regen_efficiency", "housekeeping_power"})
    battery = Battery(number(src, "battery.regen_efficiency", ba.get("regen_efficiency", 1.0),
                             lo=0.0, hi=1.0),
                      number(src, "battery.housekeeping_power", ba.get("housekeeping_power", 0.0),
                             nonneg=True, hi=MAX_MAGNITUDE, unit="W"))
    gr = mapping(src, "ground", d["ground"])
    keys(src, "ground", gr, {"mu", "N_min", "max_slip"}, ("mu",))
    ground = Ground(number(src, "ground.mu", gr["mu"], positive=True, hi=MAX_MAGNITUDE),
                    number(src, "ground.N_min", gr.get("N_min", 0.0), nonneg=True,
                           hi=MAX_MAGNITUDE, unit="N"),
                    number(src, "ground.max_slip", gr.get("max_slip", DEFAULT_MAX_SLIP),
                           positive=True, hi=0.9))
    dr = mapping(src, "drive", d["drive"])
    keys(src, "drive", dr, {"speed", "top_speed", "kp", "ki"}, ("speed", "top_speed"))
    speed, top = (number(src, f"drive.{k}", dr[k], lo=MIN_SPEED, hi=MAX_SPEED, unit="m/s")
                  for k in ("speed", "top_speed"))
    if top < speed:
        raise ConfigError(src, "drive.top_speed", f"must be >= drive.speed ({speed:g} m/s), got "
                          f"{top:g}")
    # The motors must turn the wheels at the drive speed (on flat ground at u/r): beyond their
    # no-load speed they give no torque at all, and every run would stop.
    r0 = params[wheel["radius"]]
    if MIN_WHEEL_RADIUS <= r0 <= MAX_WHEEL_RADIUS and speed / r0 >= motors.no_load_speed:
        raise ConfigError(src, "motors.no_load_speed", f"must be above the wheels' rate at "
                          f"drive.speed, {speed:g} m/s / r = {speed / r0:.4g} rad/s (the "
                          f"motors give no torque beyond {motors.no_load_speed:g} rad/s), got "
                          f"{motors.no_load_speed:g}")
    drive = Drive(speed, top,
                  kp=number(src, "drive.kp", dr.get("kp", 3.0), positive=True, hi=MAX_MAGNITUDE),
                  ki=number(src, "drive.ki", dr.get("ki", 6.0), nonneg=True, hi=MAX_MAGNITUDE))

    links = []
    for i, ln in enumerate(sequence(src, "links", d.get("links", []) or [], MAX_ENTRIES)):
        if not isinstance(ln, list) or len(ln) < 2:
            raise ConfigError(src, f"links[{i}]", "must be a list of at least two points")
        links.append(tuple(point_ref(f"links[{i}]", p) for p in ln))

    ch = optional_mapping(src, "", d, "checks")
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

    td = optional_mapping(src, "", d, "three_d")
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
        wheel_width=wwidth, grousers=grousers, tyre=tyre,
        wheels=tuple(wheels), points=points, loops=loops, bodies=tuple(bodies),
        springs=tuple(springs), motors=motors, ground=ground, drive=drive, links=tuple(links),
        checks=checks, three_d=three_d, battery=battery, source=src, raw=copy.deepcopy(d))
    if d.get("structure") is not None:
        # Links as members: a body per member, after the user's (rover_opt.rover.structure).
        rover = with_structure(rover, d["structure"])
    check_parameter_values(rover, params, src)
    check_normal_floor(rover, ground.N_min, params, src, "ground.N_min")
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


__all__ = ["REQUIRED", "TOP_KEYS", "load_rover", "rover_from_dict"]
