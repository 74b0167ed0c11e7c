"""A planar rover description as a 3D MuJoCo model (MJCF), docs/model.md §13.

The planar model lumps the two sides of a rover into one plane. The export undoes that from the
description alone:

- every body angle of the description is a rigid link; a link is *sided* (one per side, each
  with half the planar mass, inertia and spring stiffness) when it is not the root and a wheel
  standing for two physical wheels (``count: 2``) hangs from it or from a link below it, or when
  it hangs from a sided link; other links are central;
- a planar wheel with ``count: 2`` becomes a left and a right wheel, each with the description's
  per-physical-wheel mass, inertia and motor; ``count: 1`` is one wheel in the middle;
- closure loops are ``connect`` equalities between sites; springs are spatial tendons;
- ``three_d.differential``: the root body is one rocker per side and the body between them
  pitches at their mean (a joint equality), the rocker-bogie's differential;
- the root moves in the vertical plane (slides along x and z, pitch): the terrain is the same
  across the track, so a symmetric rover has no reason to roll or yaw, and a numerical
  asymmetry cannot make it drift out of the planar model's plane;
- the ground is the one the planar model rolls on, the contact points O − r·n̂ of its
  wheel-centre path (a sharp step rounded as the smoothed path rounds it), extruded across the
  track: one box per straight piece (within 1 µm), a plane when flat; with
  ``contact='planes'`` it is drawn only, and each wheel touches its own contact plane, which
  the validation keeps tangent to that ground under the wheel (no seams between boxes);
  wheels are spheres of the wheel radius; a ``wheel.stiffness``/``damping`` tyre sets their
  contact's softness (:func:`~rover_opt.export.mujoco_contact.tyre_contact`).

The model is exported at the route's start pose: every joint is zero there. Coordinates: MuJoCo x
is the planar x, z the planar y, and the left side is +y; a planar angle (counter-clockwise in
the x–y plane) is a rotation about −y.

The links are found in :mod:`rover_opt.rover.links`, the ground is built in
:mod:`rover_opt.export.mjcf_ground`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np

from rover_opt.core.errors import ConfigError
from rover_opt.core.expr import value
from rover_opt.export.mjcf_ground import GROUND_STEP, add_contact_planes, add_ground, fmt, quat_y
from rover_opt.export.mujoco_contact import PathTable, path_table, tyre_contact
from rover_opt.rover.dynamics import GRAVITY, RoverModel
from rover_opt.rover.links import Link, link_segments, mark_sides, rigid_links

# A link the planar model treats as massless (a bogie, a rocker) gets this mass and inertia:
# MuJoCo needs some on every moving body. It is taken off the heaviest body, so the total mass
# is the description's.
FILLER_MASS = 0.01       # kg
FILLER_INERTIA = 1e-5    # kg·m²
IMPRATIO = 1.0           # MuJoCo's default
#: With a tyre the friction rows share its damping C (MuJoCo's direct reference): a wheel then
#: creeps at f/(impratio·C); 10 keeps CEDRA's creep below 3 mm/s on the step (1: 25 mm/s).
TYRE_IMPRATIO = 10.0
SOLREF = (0.02, 1.0)     # MuJoCo's default contact time constant (s) and damping ratio
TIMESTEP = 2e-4          # s, stable with implicitfast and an elliptic cone
SIDES = ("left", "right")


@dataclass(frozen=True)
class PhysicalWheel:
    """One wheel of the 3D model: its planar wheel and side, and its MJCF names."""

    planar: str
    index: int          # index of the planar wheel
    side: str           # 'left', 'right' or '' (a count-1 wheel, in the middle)
    body: str
    joint: str
    actuator: str
    geom: str
    count: int          # physical wheels of its planar wheel


@dataclass(frozen=True)
class MujocoExport:
    """An exported model: the MJCF text and what the validation needs to drive and read it.

    Attributes
    ----------
    xml : str
        The MJCF model.
    wheels : tuple of PhysicalWheel
    angle_joints : dict
        Planar angle name → [(joint name, parent angle name or None)]: the hinge of each
        instance of that link (its value is the angle relative to the parent's, minus that at
        the start pose). The root angle maps to the root's pitch joint.
    ref_angles : dict
        Planar angle → its value at the start pose, rad.
    root_point : str
        Planar point the root body's origin is at (the root wheel centre, or the differential
        pivot).
    loops : tuple of (str, str)
        Site pairs that the connect equalities join (for the closure error).
    total_mass : float
        Σ of every MuJoCo body mass, kg (the description's total).
    filler_mass : float
        Mass given to links the planar model treats as massless (taken off the heaviest body).
    track : float
        Left–right wheel distance, m.
    c_start : ndarray
        Planar coordinates of the start pose.
    differential : (str, str) or None
        The rockers' joints of a differential.
    path : PathTable
        The planar wheel-centre path under the route (its ground is the exported one).
    contact : {'ground', 'planes'}
        What the wheels touch: the ground's boxes, or a contact plane each (``plane_<body>``,
        on the mocap body ``contact_<body>``, placed by the validation).
    """

    xml: str
    wheels: tuple[PhysicalWheel, ...]
    angle_joints: dict[str, list[tuple[str, str | None]]]
    ref_angles: dict[str, float]
    root_point: str
    loops: tuple[tuple[str, str], ...]
    total_mass: float
    filler_mass: float
    track: float
    c_start: np.ndarray
    differential: tuple[str, str] | None = None
    path: PathTable | None = None
    contact: str = "ground"


def _rot2(a: float) -> np.ndarray:
    """The 2×2 rotation by ``a`` (rad), counter-clockwise."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def export_mujoco(model: RoverModel, theta: np.ndarray | None = None, *,
                  mu: float | None = None, track: float | None = None,
                  ground_step: float = GROUND_STEP, timestep: float = TIMESTEP,
                  span: tuple[float, float] | None = None,
                  solref: tuple[float, float] = SOLREF, impratio: float | None = None,
                  noslip_iterations: int = 0, contact: str = "ground") -> MujocoExport:
    """Build the MJCF model of a rover on its terrain, at the route's start pose.

    Parameters
    ----------
    model : RoverModel
        The rover on the terrain to extrude (flat ground: a plane).
    theta : ndarray, optional
        Parameter values (default: the description's).
    mu : float, optional
        Friction coefficient of wheels and ground in MuJoCo (default: the description's μ).
    track : float, optional
        Left–right wheel distance, m (default: ``three_d.track``, else 0.8 × the larger of
        the ``x_guess`` spread and four wheel radii).
    ground_step : float
        Spacing of the ground profile's samples along x before it is cut into straight
        pieces, m.
    timestep : float
        MuJoCo time step, s.
    span : (float, float), optional
        The reference wheel's route (default: the model's); the ground covers it with room
        for the whole rover.
    solref : (float, float)
        MuJoCo's contact time constant (s) and damping ratio of the tyres, unless the
        description gives the tyre's ``wheel.stiffness`` and ``wheel.damping``.
    impratio : float, optional
        Ratio of friction to normal constraint impedance (above 1: less soft-contact creep;
        default :data:`IMPRATIO`, with a tyre :data:`TYRE_IMPRATIO`).
    noslip_iterations : int
        Iterations of MuJoCo's no-slip post-solver (0: off).
    contact : {'ground', 'planes'}
        The wheels touch the exported ground (a model that runs as it is), or each its own
        contact plane that :class:`~rover_opt.export.mujoco_rig.Rig` keeps tangent to that
        ground under the wheel (no seams; for the validation run).

    Returns
    -------
    MujocoExport

    Raises
    ------
    ConfigError
        A description the export cannot place in 3D (named key and why).
    AssemblyError
        The start pose cannot be assembled.
    """
    if contact not in ("ground", "planes"):
        raise ValueError(f"contact must be 'ground' or 'planes', got {contact!r}")
    R = model.rover
    if impratio is None:
        impratio = IMPRATIO if R.tyre is None else TYRE_IMPRATIO
    th = model.theta0 if theta is None else np.asarray(theta, dtype=float)
    env = dict(zip(R.parameter_names, th.tolist(), strict=True))
    radius = env[R.wheel_radius]
    mu_mj = R.ground.mu if mu is None else float(mu)
    kin = model.kin
    lo, hi = span if span is not None else kin.route(th)
    c0 = kin.assemble(lo, th)
    P = kin.positions(c0, th)
    ang = {a: float(c0[model.nw + i]) for i, a in enumerate(R.angles)}
    xg = [w.x_guess for w in R.wheels]
    tr = track if track is not None else (R.three_d.track if R.three_d.track is not None
                                          else 0.8 * max(max(xg) - min(xg), 4 * radius))

    links, home, owners = rigid_links(model)
    root = R.wheels[R.root_index].carrier
    mark_sides(model, links, root)
    diff = R.three_d.differential
    if diff is not None:
        for c in links[root].children:
            if not links[c].sided:
                raise ConfigError(R.source, "three_d.differential", f"export-mujoco: link "
                                  f"{c} hangs from the rockers but is not one per side")

    def lat(side: str) -> float:
        return {"left": tr / 2, "right": -tr / 2, "": 0.0}[side]

    def sides(lk: Link) -> tuple[str, ...]:
        return SIDES if lk.sided else ("",)

    def sfx(side: str) -> str:
        return f"_{side}" if side else ""

    # Mass elements: planar bodies onto their links (halved on sided links), wheels separately.
    masses: dict[str, list[tuple[float, float, str]]] = {k: [] for k in links}
    for b in R.bodies:
        h = home[b.com]
        if links[h].angle != b.angle:
            raise ConfigError(R.source, f"bodies.{b.name}.com", f"export-mujoco: {b.com} is not "
                              f"on the link of {b.angle}")
        masses[h].append((value(b.mass, env), value(b.inertia, env), b.com))
    m_wheel, i_wheel = value(R.wheel_mass, env), value(R.wheel_inertia, env)
    total_desc = sum(m for v in masses.values() for m, _, _ in v) + m_wheel * sum(model.counts)
    if diff is not None:
        for j in links[root].wheels:
            if R.wheels[j].count != 2:
                raise ConfigError(R.source, f"wheels[{j}].count", f"export-mujoco: "
                                  f"{R.wheels[j].name} is on the rockers of the differential, "
                                  "one per side: give it count 2")
    # Every massless link instance (and the differential's two rockers) gets a filler mass.
    n_filler = sum(len(sides(lk)) for k, lk in links.items() if not masses[k])
    if diff is not None:
        n_filler += 2
    filler_total = n_filler * FILLER_MASS
    bodies_on = [(k, i) for k, v in masses.items() for i in range(len(v))]
    if not bodies_on:
        raise ConfigError(R.source, "bodies", "export-mujoco: needs at least one massive body")
    heaviest = max(bodies_on, key=lambda ki: masses[ki[0]][ki[1]][0])
    m0, i0, com0 = masses[heaviest[0]][heaviest[1]]
    if m0 - filler_total <= 0.5 * m0:
        raise ConfigError(R.source, "bodies", "export-mujoco: the bodies are too light for the "
                          f"{FILLER_MASS} kg given to each massless link")
    # The planar mass is the sum of both sides, so the whole filler comes off it.
    masses[heaviest[0]][heaviest[1]] = (m0 - filler_total, i0, com0)
    written: list[float] = []
    mj = ET.Element("mujoco", model=R.name)
    ET.SubElement(mj, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    ET.SubElement(mj, "option", timestep=fmt(timestep), integrator="implicitfast",
                  cone="elliptic", gravity=fmt([0, 0, -GRAVITY]), impratio=fmt(impratio),
                  noslip_iterations=str(int(noslip_iterations)))
    ET.SubElement(mj, "size", memory="20M")
    default = ET.SubElement(mj, "default")
    ET.SubElement(default, "geom", contype="0", conaffinity="0", rgba="0.3 0.45 0.7 1")
    vis = ET.SubElement(mj, "visual")
    ET.SubElement(vis, "global", offwidth="1280", offheight="720")
    world = ET.SubElement(mj, "worldbody")
    ET.SubElement(world, "light", pos="0 -3 4", dir="0 0.6 -0.8", directional="true")
    # The ground covers the wheels from the route's start pose to its end pose.
    c1 = kin.assemble(hi, th)
    P1 = kin.positions(c1, th)
    ends = [Q[w.centre][0] for Q in (P, P1) for w in R.wheels]
    s_ends = np.concatenate([c0[:model.nw], c1[:model.nw]])
    room = 2 * radius + 0.3
    table = path_table(model, th, (float(s_ends.min()) - room, float(s_ends.max()) + room),
                       ground_step)
    add_ground(table.profile(), (min(ends), max(ends)), world, tr, radius, mu_mj,
               collide=contact == "ground")

    # Frames at the start pose: origin at the pivot, rotated by the link's angle (the root and
    # the differential's body: not rotated, so that the root's slides are along world x and z).
    root_pt = diff if diff is not None else R.wheels[R.root_index].centre
    p_root = P[root_pt]

    def frame(k: str, is_root_body: bool) -> tuple[np.ndarray, float]:
        lk = links[k]
        if is_root_body:
            return p_root, 0.0
        return P[lk.pivot], ang[lk.angle]

    def local(p: np.ndarray, origin: np.ndarray, a: float) -> np.ndarray:
        return _rot2(a).T @ (np.asarray(p) - origin)

    def pos3(xz: np.ndarray, y: float) -> list[float]:
        return [float(xz[0]), y, float(xz[1])]

    # A spring or loop between a central link and a sided one is one per side: the central
    # end then needs a site in each side's plane (not in the middle, which would slant it).
    def per_side(p: str) -> bool:  # the point exists once per side
        return links[home[p]].sided or (diff is not None and home[p] == root)

    side_sites: set[tuple[str, str]] = set()
    pairs = list(R.loops.values()) + [(sp.a, sp.b) for sp in R.springs]
    for a, b in pairs:
        sa, sb = per_side(a), per_side(b)
        for p_, other in ((a, sb), (b, sa)):
            if other and not per_side(p_):
                side_sites |= {(p_, sd) for sd in SIDES}
    angle_joints: dict[str, list[tuple[str, str | None]]] = {a: [] for a in R.angles}
    wheels: list[PhysicalWheel] = []
    site_names: set[str] = set()

    def inertial(el: ET.Element, items: list[tuple[float, float, str]], origin: np.ndarray,
                 a: float, y: float, half: int) -> None:
        if not items:
            ET.SubElement(el, "inertial", pos="0 0 0", mass=fmt(FILLER_MASS),
                          diaginertia=fmt([FILLER_INERTIA] * 3))
            written.append(FILLER_MASS)
            return
        # One point mass per planar body on this link: combine (parallel-axis in the plane).
        ms = np.array([m for m, _, _ in items]) / half
        cs = np.array([local(P[c], origin, a) for _, _, c in items])
        mt = float(ms.sum())
        cg = (ms[:, None] * cs).sum(0) / mt
        iy = float(sum(i / half for _, i, _ in items)
                   + sum(m * float(np.sum((c - cg) ** 2)) for m, c in zip(ms, cs, strict=True)))
        ET.SubElement(el, "inertial", pos=fmt(pos3(cg, 0.0)), mass=fmt(mt),
                      diaginertia=fmt([iy, iy, iy]))
        written.append(mt)

    def add_link(k: str, parent_el: ET.Element, parent_frame: tuple, parent_y: float,
                 side: str, is_root_body: bool = False, rocker: bool = False) -> None:
        lk = links[k]
        origin, a = frame(k, is_root_body)
        if rocker:
            origin, a = P[diff], ang[lk.angle]
        y = lat(side)
        name = ("body" if is_root_body and diff is not None else k) + sfx(side)
        po, pa = parent_frame
        rel = local(origin, po, pa)
        el = ET.SubElement(parent_el, "body", name=name,
                           pos=fmt(pos3(rel, y - parent_y)), quat=fmt(quat_y(a - pa)))
        half = 2 if lk.sided else 1  # the root (body or rockers) is never sided
        if is_root_body:
            ET.SubElement(el, "joint", name="root_x", type="slide", axis="1 0 0")
            ET.SubElement(el, "joint", name="root_z", type="slide", axis="0 0 1")
            ET.SubElement(el, "joint", name="root_pitch", type="hinge", axis="0 -1 0")
            angle_joints[lk.angle].append(("root_pitch", None))
            if diff is not None:  # the body of the differential: the root's mass, no wheels
                inertial(el, masses[k], origin, a, y, 1)
                ET.SubElement(el, "site", name=f"{diff}", pos="0 0 0", size="0.01")
                for sd in SIDES:
                    add_link(k, el, (origin, a), y, sd, rocker=True)
                return
        else:
            jn = f"j_{k}{sfx(side)}"
            ET.SubElement(el, "joint", name=jn, type="hinge", axis="0 -1 0")
            parent_angle = links[lk.parent].angle if lk.parent is not None else None
            if not rocker:  # a rocker's angle is the body's pitch ± the differential's swing
                angle_joints[lk.angle].append((jn, parent_angle))
        inertial(el, [] if rocker else masses[k], origin, a, y, half)
        for p in lk.points:
            if p + sfx(side) in site_names:  # a pivot: already on the parent link
                continue
            # Its site, and on a central link one in each side's plane where needed.
            extra = [sd for sd in SIDES if not side and (p, sd) in side_sites]
            for sd, dy in [(side, 0.0)] + [(sd, lat(sd) - y) for sd in extra]:
                site_names.add(p + sfx(sd))
                ET.SubElement(el, "site", name=p + sfx(sd),
                              pos=fmt(pos3(local(P[p], origin, a), dy)),
                              size="0.008", rgba="0.9 0.5 0.1 1")
        for seg in link_segments(R, owners, k):
            a_, b_ = (pos3(local(P[q], origin, a), 0.0) for q in seg)
            if np.linalg.norm(np.subtract(a_, b_)) > 1e-6:
                ET.SubElement(el, "geom", type="capsule", size="0.012",
                              fromto=fmt(list(a_) + list(b_)), group="1")
        for j in lk.wheels:
            w = R.wheels[j]
            wsides = SIDES if (w.count == 2 and not (lk.sided or rocker)) else (side,)
            for ws in wsides:
                wname = f"{w.name}{sfx(ws)}"
                dy = lat(ws) - y
                wb = ET.SubElement(el, "body", name=wname,
                                   pos=fmt(pos3(local(P[w.centre], origin, a), dy)))
                ET.SubElement(wb, "inertial", pos="0 0 0", mass=fmt(m_wheel),
                              diaginertia=fmt([i_wheel / 2, i_wheel, i_wheel / 2]))
                written.append(m_wheel)
                ET.SubElement(wb, "joint", name=f"spin_{wname}", type="hinge", axis="0 1 0")
                # priority: the tyre's contact parameters, not a mix with the ground's
                ET.SubElement(wb, "geom", name=f"tyre_{wname}", type="sphere",
                              size=fmt(radius), contype="1" if contact == "ground" else "0",
                              conaffinity="0", condim="3", priority="1",
                              solref=fmt(solref),
                              friction=fmt([mu_mj, 0.0, 0.0]), rgba="0.15 0.15 0.15 0.6")
                ET.SubElement(wb, "site", name=f"centre_{wname}", pos="0 0 0", size="0.01")
                wheels.append(PhysicalWheel(w.name, j, ws, wname, f"spin_{wname}",
                                            f"motor_{wname}", f"tyre_{wname}", w.count))
        for c in lk.children:
            for cs_ in sides(links[c]):
                if (lk.sided or rocker) and cs_ != side:
                    continue
                add_link(c, el, (origin, a), y, cs_)

    add_link(root, world, (np.zeros(2), 0.0), 0.0, "", is_root_body=True)

    # Loops, springs, the differential, motors.
    eq = ET.SubElement(mj, "equality")
    loops = []
    for lname, (a, b) in R.loops.items():
        both = per_side(a) or per_side(b)
        for side in (SIDES if both else ("",)):
            sa, sb = a + sfx(side), b + sfx(side)
            ET.SubElement(eq, "connect", name=f"{lname}{sfx(side)}", site1=sa, site2=sb)
            loops.append((sa, sb))
    differential = None
    if diff is not None:
        jl, jr = f"j_{root}_left", f"j_{root}_right"
        ET.SubElement(eq, "joint", name="differential", joint1=jl, joint2=jr,
                      polycoef="0 -1 0 0 0", solref="0.005 1")
        differential = (jl, jr)
    tendon = ET.SubElement(mj, "tendon")
    for sp in R.springs:
        both = per_side(sp.a) or per_side(sp.b)
        k_s, l0 = value(sp.stiffness, env), value(sp.free_length, env)
        # MuJoCo's tendon spring is k·(L − springlength): an initial tension F_i is the same
        # line with the free length shifted by F_i/k.
        l0 -= value(sp.initial_tension, env) / k_s
        for side in (SIDES if both else ("",)):
            sa, sb = sp.a + sfx(side), sp.b + sfx(side)
            t = ET.SubElement(tendon, "spatial", name=f"{sp.name}{sfx(side)}",
                              stiffness=fmt(k_s / (2 if both else 1)), springlength=fmt(l0),
                              width="0.004", rgba="0.8 0.2 0.2 1")
            ET.SubElement(t, "site", site=sa)
            ET.SubElement(t, "site", site=sb)
    act = ET.SubElement(mj, "actuator")
    mo = R.motors
    for w in wheels:
        # A DC motor: τ = τ_stall·(ctrl − ω/ω0), ctrl in [−1, 1]: at full command the torque
        # falls with speed along the planar model's torque–speed line.
        ET.SubElement(act, "general", name=w.actuator, joint=w.joint, ctrlrange="-1 1",
                      gainprm=fmt(mo.stall_torque),
                      biastype="affine",
                      biasprm=fmt([0.0, 0.0, -mo.stall_torque / mo.no_load_speed]))
    if contact == "planes":
        add_contact_planes(mj, world, table, [(w.body, w.geom, lat(w.side)) for w in wheels],
                           [P[R.wheels[w.index].centre] for w in wheels], radius, mu_mj,
                           solref)
    if R.tyre is not None:
        _tyre_softness(mj, R, [w.body for w in wheels], contact)
    ET.indent(mj, space="  ")
    xml = ET.tostring(mj, encoding="unicode")
    total = float(sum(written))
    if abs(total - total_desc) > 1e-9 * total_desc:  # the bookkeeping above is wrong: a bug
        raise RuntimeError(f"export-mujoco: {total} kg written for a {total_desc} kg rover")
    return MujocoExport(xml, tuple(wheels), angle_joints, ang, root_pt, tuple(loops), total,
                        filler_total, float(tr), c0, differential, table, contact)


def _tyre_softness(mj: ET.Element, R: Any, bodies: list[str], contact: str) -> None:
    """Set each wheel's contact from the description's tyre (its pair, or its geom): MuJoCo's
    direct stiffness and damping scale with the contact's inverse mass, which only the
    compiled model knows (``body_invweight0``; the ground is static, so the wheel's alone)."""
    from rover_opt.export.mujoco_import import import_mujoco  # the tyre needs the compiled model

    mujoco = import_mujoco()
    m = mujoco.MjModel.from_xml_string(ET.tostring(mj, encoding="unicode"))
    by_geom = {}
    for b in bodies:
        D = float(m.body_invweight0[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b), 0])
        by_geom[f"tyre_{b}"] = tyre_contact(R.tyre, D)
    els = (mj.iter("pair") if contact == "planes" else
           (g for g in mj.iter("geom") if g.get("name", "").startswith("tyre_")))
    for el in els:
        ref, imp = by_geom[el.get("geom1", el.get("name"))]
        el.set("solref", fmt(ref))
        el.set("solimp", fmt(imp))
