"""Links as real members: mass, centre of mass and inertia from the link lengths.

A description's ``structure:`` block names materials, cross-sections and links; each link is a
tree of straight members between the description's points, all fixed in one rigid frame (an
entry of ``angles``), and ``joints`` puts point masses of pins and bearings at link vertices.
:func:`with_structure` reads it and adds one body per member: a uniform slender rod (mass
ρ·A·L, inertia m·L²/12 about its centre) with the joint masses that fall to it, its mass,
inertia and centre of mass written as expressions of the parameters, so the whole machinery,
the design NLP included, sees them as any body, with their derivatives in the lengths.

A body per member, not per link: the expressions stay short (at most ``MAX_PARSED_CHARS``
characters, :mod:`rover_opt.core.expr`, even with tube sizes as parameters), and bodies on one
frame add up to the link, which :func:`structure_mass` reports. Areas: round
tube (outer diameter D, wall t) A = π(D² − (D−2t)²)/4 = π·t·(D − t); square tube (side a)
A = a² − (a−2t)² = 4·t·(a − t); or only a ``mass_per_length`` (and no stress check).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.config import brief, choice, integer, keys, label, mapping, number, sequence
from rover_opt.core.errors import ConfigError
from rover_opt.core.expr import MAX_PARSED_CHARS, ExprError, evaluate, names_in, value
from rover_opt.rover.description import (
    MAX_ENTRIES,
    MAX_MAGNITUDE,
    MAX_WHEEL_COUNT,
    Body,
    Material,
    Member,
    PointDef,
    RoverDescription,
    Section,
    Structure,
    StructureLink,
)

SHAPES = ("round_tube", "square_tube")
# Bounds of a structure: beyond them a value was mistyped.
MAX_DENSITY = 3.0e4        # kg/m³ (osmium is 2.26e4)
MAX_STRENGTH = 1.0e10      # Pa, yield strength (the strongest steels are near 3e9)
MAX_MODULUS = 1.0e12       # Pa (diamond is 1.2e12)
MAX_SECTION = 1.0          # m, outer size of a tube
MAX_LINEAR_MASS = 1.0e3    # kg/m
MAX_JOINT_MASS = 1.0e3     # kg

Expr = str | float


# ---- expressions -------------------------------------------------------------------------
def _num(x: float) -> str:
    """A number as short as it can be written to 12 significant digits."""
    x = float(x)
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    r, g = repr(x), f"{x:.12g}"
    return r if len(r) <= len(g) else g


def _p(e: Expr, base: bool = False, divisor: bool = False) -> str:
    """``e`` as a factor of a product, the divisor of a quotient or the base of a power, in
    parentheses where a sum, a sign or a lower operator would leak."""
    s = _num(e) if isinstance(e, float) else e
    n = ast.parse(s, mode="eval").body
    bare = isinstance(n, ast.Name) or (isinstance(n, ast.Constant) and not s.startswith("-"))
    if not bare and not base and isinstance(n, ast.BinOp):
        bare = isinstance(n.op, ast.Pow) or not divisor and isinstance(n.op, (ast.Mult, ast.Div))
    return s if bare else f"({s})"


def _add(*es: Expr) -> Expr:
    c = sum(e for e in es if isinstance(e, float))
    parts = [e for e in es if isinstance(e, str)]
    if not parts:
        return float(c)
    return "+".join(parts + ([_num(c)] if c else [])).replace("+-", "-")


def _mul(*es: Expr) -> Expr:
    c = math.prod(e for e in es if isinstance(e, float))
    parts = [_p(e) for e in es if isinstance(e, str)]
    if not parts or c == 0:
        return float(c)
    body = "*".join(parts)
    return body if c == 1 else f"-{body}" if c == -1 else f"{_num(c)}*{body}"


def _div(a: Expr, b: Expr) -> Expr:
    return a / b if isinstance(a, float) and isinstance(b, float) else \
        f"{_p(a)}/{_p(b, divisor=True)}"


def _pow(a: Expr, k: float) -> Expr:
    return a**k if isinstance(a, float) else f"{_p(a, base=True)}**{_num(k)}"


def _e(e: str | float | int) -> Expr:
    """An offset as the builders take it: a float, or a string that is not a number."""
    return e if isinstance(e, str) else float(e)


# ---- sections ----------------------------------------------------------------------------
def _area(section: Section) -> tuple[float, Expr]:
    """A tube's area as a constant factor times the rest (so that products fold it), m²."""
    D, t = (e if isinstance(e, str) else float(e) for e in (section.outer, section.wall))
    return (math.pi if section.shape == "round_tube" else 4.0), _mul(t, _add(D, _mul(-1.0, t)))


def section_area(section: Section) -> Expr:
    """A tube section's area A, m², as an expression of the parameters."""
    return _mul(*_area(section))


def _linear_mass(structure: Structure, link: StructureLink) -> tuple[float, Expr]:
    """kg/m of the planar link (``count`` physical links) as a constant times the rest."""
    s = structure.sections[link.section]
    if s.shape is None:
        mpl = s.mass_per_length
        return (float(link.count), mpl) if isinstance(mpl, str) else (link.count * mpl, 1.0)
    assert link.material is not None
    coef, rest = _area(s)
    return link.count * structure.materials[link.material].density * coef, rest


def mass_per_length(structure: Structure, link: StructureLink) -> Expr:
    """ρ·A of a link's members (or its section's ``mass_per_length``) times its ``count``,
    kg/m of the planar link."""
    return _mul(*_linear_mass(structure, link))


# ---- reading -----------------------------------------------------------------------------
def _expr(src: str, key: str, v: Any, params: Mapping[str, float], hi: float | None = None,
          what: str = "") -> Expr:
    """A number or an expression of the parameters; with ``hi``, its value at them must be in
    (0, hi] (``what`` names it)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ConfigError(src, key, f"must be a number or an expression of parameters, got "
                          f"{brief(v)}")
    e = v if isinstance(v, str) else number(src, key, v, lo=-MAX_MAGNITUDE, hi=MAX_MAGNITUDE)
    try:
        unknown = sorted(names_in(e) - set(params) - {"pi"})
        x = value(e, params)
    except ExprError as err:
        raise ConfigError(src, key, str(err)) from None
    if unknown:
        raise ConfigError(src, key, f"unknown parameter {unknown[0]!r} in '{e}'")
    if hi is not None and not 0 < x <= hi:
        raise ConfigError(src, key, f"must be > 0 and <= {hi:g} ({what}), got {x:g}"
                          + (f" ('{e}' at the parameter values)" if isinstance(e, str) else ""))
    return e


def _material(src: str, key: str, m: Any) -> Material:
    m = mapping(src, key, m)
    bounds = {"density": (MAX_DENSITY, "kg/m³"), "yield_strength": (MAX_STRENGTH, "Pa"),
              "youngs_modulus": (MAX_MODULUS, "Pa")}
    keys(src, key, m, set(bounds), ("density", "yield_strength"))
    return Material(**{k: number(src, f"{key}.{k}", v, positive=True, hi=bounds[k][0],
                                 unit=bounds[k][1]) for k, v in m.items()})


def _section(src: str, key: str, s: Any, params: Mapping[str, float]) -> Section:
    s = mapping(src, key, s)
    if "mass_per_length" in s:
        keys(src, key, s, {"mass_per_length"})
        return Section(mass_per_length=_expr(src, key + ".mass_per_length",
                                             s["mass_per_length"], params, MAX_LINEAR_MASS,
                                             "kg/m"))
    keys(src, key, s, {"shape", "outer", "wall", "mass_per_length"}, ("shape", "outer", "wall"))
    # wall > 0 and wall < outer/2 are physical quantities (checked at any parameter values).
    return Section(choice(src, key + ".shape", s["shape"], SHAPES, "the shapes"),
                   _expr(src, key + ".outer", s["outer"], params, MAX_SECTION,
                         "the outer size, m"), _expr(src, key + ".wall", s["wall"], params))


def _ancestors(rover: RoverDescription, p: str) -> list[str]:
    """p, its base, its base's base … up to the root wheel's centre, or to a midpoint or a
    world-offset point (its offsets cannot be stepped through in one frame)."""
    out = [p]
    while (d := rover.points.get(out[-1])) is not None and d.mid is None and d.angle:
        out.append(d.base)
    return out


def _vertex(src: str, key: str, rover: RoverDescription, p: Any) -> str:
    root = rover.wheels[rover.root_index].centre
    if not isinstance(p, str) or (p not in rover.points and p != root):
        raise ConfigError(src, key, f"unknown point {brief(p)}; points: "
                          + ", ".join([root, *rover.points]))
    d = rover.points.get(p)
    if d is not None and d.mid is not None:
        raise ConfigError(src, key, f"{p} is a midpoint ({{mid: [{d.mid[0]}, {d.mid[1]}]}}): a "
                          "member joins points fixed in one frame by an offset; give it as "
                          "[base, angle, [dx, dy]]")
    if d is not None and d.angle is None:
        raise ConfigError(src, key, f"{p} has a world offset (angle null): it is fixed in no "
                          "frame, so no member can join it")
    return p


def _member(src: str, key: str, rover: RoverDescription, a: str, b: str
            ) -> tuple[str, Member]:
    """The frame in which a and b are both fixed, and the member a → b in its coordinates."""
    if a == b:
        raise ConfigError(src, key, f"a member joins {a} to itself")
    A, B = _ancestors(rover, a), _ancestors(rover, b)
    common = next((n for n in A if n in B), None)
    if common is None:
        raise ConfigError(src, key, f"{a} and {b} are fixed in no common frame (their offset "
                          "chains meet only through a midpoint or a world offset)")
    steps = [(n, 1.0) for n in B[:B.index(common)]] + [(n, -1.0) for n in A[:A.index(common)]]
    frames = sorted({rover.points[n].angle for n, _ in steps})
    if len(frames) != 1:
        raise ConfigError(src, key, f"{a} and {b} are on different frames (the offsets from "
                          f"{common} turn with {' and '.join(frames)}): a member joins two "
                          "points of one rigid frame")
    vec = [_add(*(_mul(sgn, _e(rover.points[n].offset[i])) for n, sgn in steps))
           for i in range(2)]
    return frames[0], Member(a, b, *vec)


def _link(src: str, key: str, rover: RoverDescription, ln: Any, sections: dict[str, Section],
          materials: dict[str, Material], name: str) -> StructureLink:
    ln = mapping(src, key, ln)
    keys(src, key, ln, {"points", "members", "section", "material", "count"}, ("section",))
    if ("points" in ln) == ("members" in ln):
        raise ConfigError(src, key, "needs either points (a polyline) or members (a list of "
                          "[a, b] pairs)" + (", not both" if "points" in ln else "; neither "
                                             "is given"))
    kind = "points" if "points" in ln else "members"
    items = sequence(src, f"{key}.{kind}", ln[kind], MAX_ENTRIES)
    if kind == "points":
        pts = [_vertex(src, f"{key}.points[{i}]", rover, p) for i, p in enumerate(items)]
        pairs = [(f"{key}.points", a, b) for a, b in zip(pts[:-1], pts[1:], strict=True)]
    else:
        pairs = []
        for i, m in enumerate(items):
            k = f"{key}.members[{i}]"
            if not (isinstance(m, list) and len(m) == 2):
                raise ConfigError(src, k, "must be a pair of points [a, b]")
            pairs.append((k, _vertex(src, k, rover, m[0]), _vertex(src, k, rover, m[1])))
    if not pairs:
        raise ConfigError(src, f"{key}.{kind}", "must list at least two points"
                          if kind == "points" else "must list at least one member")
    section = choice(src, key + ".section", ln["section"], sections, "the sections")
    tube = sections[section].shape is not None
    if tube != ("material" in ln):
        why = (f"missing (section {section} is a tube: its material gives its density and "
               f"strength); materials: {', '.join(materials)}" if tube else f"section "
               f"{section} gives its mass per length and has no stress check: no material")
        raise ConfigError(src, key + ".material", why)
    material = choice(src, key + ".material", ln["material"], materials, "the materials") \
        if tube else None
    frame, members = None, []
    for k, a, b in pairs:
        f, m = _member(src, k, rover, a, b)
        if frame is not None and f != frame:
            raise ConfigError(src, k, f"member {a}–{b} is on frame {f}, the link's first member "
                              f"on {frame}: a link is one rigid body")
        frame = f
        members.append(m)
    _check_tree(src, key, members)
    count = integer(src, key + ".count", ln.get("count", 1), 1, MAX_WHEEL_COUNT)
    return StructureLink(name, frame, section, material, tuple(members), count)


def _check_tree(src: str, key: str, members: list[Member]) -> None:
    """Members must form a tree (connected, no cycle): its internal forces follow the loads."""
    verts = list(dict.fromkeys(p for m in members for p in (m.a, m.b)))
    reached = {verts[0]} | {q for _, _, q in tree(members, verts[0])}
    if len(reached) != len(verts):
        far = next(v for v in verts if v not in reached)
        raise ConfigError(src, key, f"its members are not connected ({far} is not joined to "
                          f"{verts[0]}): a link's members must form a tree")
    if len(members) != len(verts) - 1:
        raise ConfigError(src, key, f"its {len(members)} members on {len(verts)} points form a "
                          f"cycle or repeat a member: a link's members must form a tree "
                          f"({len(verts) - 1} members on {len(verts)} points)")


def tree(members: tuple[Member, ...] | list[Member], root: str) -> list[tuple[int, str, str]]:
    """The members breadth first from ``root``: (index, near end, far end); a member that
    closes a cycle, or that no path from the root reaches, is left out."""
    out, seen, todo = [], {root}, [root]
    while todo:
        v = todo.pop(0)
        for i, m in enumerate(members):
            for p, q in ((m.a, m.b), (m.b, m.a)):
                if p == v and q not in seen:
                    seen.add(q)
                    todo.append(q)
                    out.append((i, p, q))
    return out


def vertices(link: StructureLink) -> list[str]:
    """A link's points in the order its members first name them (the first is its origin)."""
    return list(dict.fromkeys(p for m in link.members for p in (m.a, m.b)))


def with_structure(rover: RoverDescription, data: Any) -> RoverDescription:
    """Read a ``structure:`` block (``materials``, ``sections``, ``links`` and optional
    ``joints``, point → kg) into ``rover`` (a description without one):
    ``structure`` set, a body per member after the user's bodies, and their centres of mass
    (names in ``structure.bodies`` and ``structure.points``).

    Raises
    ------
    ConfigError
        Unknown or missing keys, names, points, sections or materials; numbers out of range;
        a member between points of different frames, at a midpoint or at a world offset;
        members that are no tree; two links on one frame; a joint at no link vertex;
        generated names that clash with the description's.
    """
    src, params = rover.source, rover.parameters
    d = mapping(src, "structure", data)
    keys(src, "structure", d, {"materials", "sections", "links", "joints"},
         ("materials", "sections", "links"))
    materials = {str(k): _material(src, f"structure.materials.{k}", v)
                 for k, v in mapping(src, "structure.materials", d["materials"],
                                     MAX_ENTRIES).items()}
    sections = {str(k): _section(src, f"structure.sections.{k}", v, params)
                for k, v in mapping(src, "structure.sections", d["sections"],
                                    MAX_ENTRIES).items()}
    links: list[StructureLink] = []
    for name, ln in mapping(src, "structure.links", d["links"], MAX_ENTRIES).items():
        key = f"structure.links.{name}"
        link = _link(src, key, rover, ln, sections, materials, label(src, key, name))
        other = next((o for o in links if o.frame == link.frame), None)
        if other is not None:
            raise ConfigError(src, key, f"on frame {link.frame}, like link {other.name}: at "
                              "most one link per frame (so that its internal forces are "
                              "determinate); join them into one tree")
        links.append(link)
    if not links:
        raise ConfigError(src, "structure.links", "must name at least one link")
    joints, owner = {}, {}
    for p, m in mapping(src, "structure.joints", d.get("joints", {}) or {}, MAX_ENTRIES).items():
        key = f"structure.joints.{p}"
        ln = next((x for x in links if p in vertices(x)), None)
        if ln is None:
            known = p in rover.points or p == rover.wheels[rover.root_index].centre
            allowed = dict.fromkeys(v for x in links for v in vertices(x))
            raise ConfigError(src, key, (f"{p} is a vertex of no link" if known else
                                         f"unknown point {brief(p)}")
                              + "; link vertices: " + ", ".join(allowed))
        joints[str(p)] = number(src, key, m, positive=True, hi=MAX_JOINT_MASS, unit="kg")
        owner[str(p)] = ln.name
    st = Structure(materials, sections, tuple(links), joints, owner)
    taken = {"body": ("bodies", {u.name for u in rover.bodies}),
             "point": ("points", {rover.wheels[rover.root_index].centre, *rover.points})}
    bodies, points = [], {}
    for ln_name, body, pt in _generate(src, st):
        for what, name in (("body", body.name), ("point", body.com)):
            at, names = taken[what]
            if name in names:
                raise ConfigError(src, f"structure.links.{ln_name}", f"its generated {what} "
                                  f"{name} clashes with {at}.{name}: rename the link or the "
                                  f"{what}")
        bodies.append(body)
        points[body.com] = pt
    st = replace(st, bodies=tuple(b.name for b in bodies), points=tuple(points))
    return replace(rover, structure=st, bodies=rover.bodies + tuple(bodies),
                   points={**rover.points, **points})


# ---- generated bodies --------------------------------------------------------------------
def _generate(src: str, st: Structure) -> list[tuple[str, Body, PointDef]]:
    """One body per member, with its centre-of-mass point: the rod and the joint masses at
    its ends that fall to it (each joint to the first member of its link that ends there)."""
    out = []
    for ln in st.links:
        k = _linear_mass(st, ln)
        todo = {p for p, owner in st.joint_link.items() if owner == ln.name}
        for i, m in enumerate(ln.members):
            ends = [st.joints[p] if p in todo else 0.0 for p in (m.a, m.b)]
            todo -= {m.a, m.b}
            mass, inertia, com = _rod(k, m, *ends)
            name, pt = f"{ln.name}_m{i}", f"C_{ln.name}_m{i}"
            n = max(len(e) if isinstance(e, str) else 0 for e in (mass, inertia, *com))
            if n > MAX_PARSED_CHARS:
                raise ConfigError(src, f"structure.links.{ln.name}", f"member {m.a}–{m.b}: its "
                                  f"mass, inertia or centre of mass is an expression of {n} "
                                  f"characters, more than {MAX_PARSED_CHARS}; write its offsets "
                                  "or section with fewer terms")
            out.append((ln.name, Body(name, ln.frame, mass, inertia, pt),
                        PointDef(m.a, ln.frame, com)))
    return out


def _rod(k: tuple[float, Expr], m: Member, mA: float, mB: float
         ) -> tuple[Expr, Expr, tuple[Expr, Expr]]:
    """Mass, inertia about the centre of mass and centre of mass (from ``m.a``, in the frame)
    of a uniform rod of k = k[0]·k[1] kg/m with point masses mA at a and mB at b: with
    m0 = k·L, S = mA + mB, P = mA·mB, M = m0 + S, the centre of mass is (m0/2 + mB)/M of the
    way and I = L²·(m0·(m0 + 4S)/12 + P)/M = L²·(k²L²/12 + k·S·L/3 + P)/M (a rod: k·L³/12)."""
    kc, kr = k
    d = (_e(m.dx), _e(m.dy))
    X = _add(*(_pow(e, 2.0) for e in d))
    L, S = _pow(X, 0.5), mA + mB
    mass = _add(_mul(kc, kr, L), S)
    if S == 0:
        return mass, _mul(kc / 12, kr, _pow(X, 1.5)), (_mul(0.5, d[0]), _mul(0.5, d[1]))
    frac = _div(_add(_mul(0.5 * kc, kr, L), mB), mass)
    top = _add(_mul(kc * kc / 12, kr, kr, X), _mul(kc * S / 3, kr, L), mA * mB)
    return mass, _div(_mul(X, top), mass), (_mul(d[0], frac), _mul(d[1], frac))


# ---- what the structure weighs -------------------------------------------------------------
@dataclass(frozen=True)
class LinkMass:
    """One link at parameter values: its frame, the ``lengths`` of its members (m), its
    ``mass`` with the joint masses it carries (kg), its centre of mass ``com`` in its frame
    from its first vertex (m) and its ``inertia`` about that (kg·m²)."""

    name: str
    frame: str
    lengths: tuple[float, ...]
    mass: float
    com: tuple[float, float]
    inertia: float


@dataclass(frozen=True)
class StructureMass:
    """Every link (:class:`LinkMass`) and their total mass, kg (joint masses included)."""

    links: tuple[LinkMass, ...]
    total: float

    def link(self, name: str) -> LinkMass:
        return next(x for x in self.links if x.name == name)


def link_symbols(rover: RoverDescription, link: StructureLink, env: Mapping[str, Any]
                 ) -> dict[str, Any]:
    """A link's ``lengths``, ``mass``, ``com`` and ``inertia`` (as :class:`LinkMass`) from
    its members and joints, with the parameters in ``env`` (CasADi symbols or floats)."""
    st = rover.structure
    assert st is not None
    vec = [ca.vertcat(evaluate(m.dx, env), evaluate(m.dy, env)) for m in link.members]
    verts = vertices(link)
    off = {verts[0]: ca.DM.zeros(2)}
    for i, p, q in tree(link.members, verts[0]):
        off[q] = off[p] + (vec[i] if q == link.members[i].b else -vec[i])
    k = evaluate(mass_per_length(st, link), env)
    lengths = [ca.norm_2(v) for v in vec]
    parts = [(k * L, 0.5 * (off[m.a] + off[m.b]), k * L**3 / 12)
             for m, L in zip(link.members, lengths, strict=True)]
    parts += [(st.joints[p], off[p], 0.0) for p in verts if st.joint_link.get(p) == link.name]
    M = sum(p[0] for p in parts)
    C = sum((p[0] * p[1] for p in parts), ca.DM.zeros(2)) / M
    I = sum(p[2] + p[0] * ca.sumsqr(p[1] - C) for p in parts)
    return {"lengths": lengths, "mass": M, "com": C, "inertia": I}


def structure_mass(rover: RoverDescription, theta: np.ndarray | Mapping[str, float] | None = None
                   ) -> StructureMass:
    """Mass, centre of mass and inertia of every structured link of ``rover`` at parameter
    values ``theta`` (in the description's order, or some by name; default its own)."""
    if rover.structure is None:
        raise ValueError(f"{rover.source}: the description has no structure")
    vals = dict(rover.parameters) if theta is None or isinstance(theta, Mapping) else dict(
        zip(rover.parameters, np.asarray(theta, dtype=float).tolist(), strict=True))
    vals.update({k: float(v) for k, v in (theta.items() if isinstance(theta, Mapping) else ())})
    out = []
    for ln in rover.structure.links:
        s = link_symbols(rover, ln, vals)
        com = np.asarray(ca.DM(s["com"])).ravel()
        out.append(LinkMass(ln.name, ln.frame, tuple(float(L) for L in s["lengths"]),
                            float(s["mass"]), (float(com[0]), float(com[1])),
                            float(s["inertia"])))
    return StructureMass(tuple(out), float(sum(x.mass for x in out)))


def total_mass_function(rover: RoverDescription) -> ca.Function:
    """``theta -> mass``: the whole rover's mass, kg (bodies, generated ones included, and
    every physical wheel), as a CasADi function of the parameters; the same sum as the
    ``mass`` output of :attr:`~rover_opt.rover.dynamics.RoverModel.cg`, without a model."""
    theta = ca.SX.sym("theta", len(rover.parameters))
    env = {n: theta[i] for i, n in enumerate(rover.parameters)}
    m = sum((evaluate(b.mass, env) for b in rover.bodies), ca.SX(0))
    m += sum(w.count for w in rover.wheels) * evaluate(rover.wheel_mass, env)
    return ca.Function("total_mass", [theta], [m], ["theta"], ["mass"])


__all__ = ["LinkMass", "StructureMass", "link_symbols", "mass_per_length", "section_area",
           "structure_mass", "total_mass_function", "tree", "vertices", "with_structure"]
