"""The ground of the MuJoCo model, and the MJCF attribute text it shares with the rover's
bodies (docs/model.md §13).

The ground is the profile the planar model rolls on (the contact points of its wheel-centre
path, :mod:`rover_opt.export.mujoco_contact`) extruded across the track: a plane when flat,
else one box per straight piece of the profile (within :data:`GROUND_TOL`). For the validation
each wheel touches instead its own contact plane, kept tangent to that ground under the wheel
(:func:`add_contact_planes`, :func:`plane_pose`): a wheel crossing the joint of two boxes
touches both, and the doubled contact stiffness there lifts it (a spike in N at every seam).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

GROUND_STEP = 5e-4       # m between samples of the ground profile along x
GROUND_TOL = 1e-6        # m: the boxes of the ground stay this close to the profile
GROUND_DEPTH = 0.05      # m: half-thickness of a ground box


def fmt(v: Any) -> str:
    """An MJCF attribute value: a number, or numbers separated by spaces.

    Parameters
    ----------
    v : float or sequence of float

    Returns
    -------
    str
        Each number to 10 significant digits (``%.10g``).
    """
    if isinstance(v, (list, tuple, np.ndarray)):
        return " ".join(fmt(x) for x in v)
    return f"{float(v):.10g}"


def quat_y(phi: float) -> list[float]:
    """The quaternion of a planar angle.

    Parameters
    ----------
    phi : float
        Planar angle, rad: counter-clockwise in the x–z plane seen from −y (the planar
        view), i.e. about −y.

    Returns
    -------
    list of float
        ``[w, x, y, z]``.
    """
    return [math.cos(phi / 2), 0.0, -math.sin(phi / 2), 0.0]


def add_ground(profile: tuple[np.ndarray, np.ndarray], wheels_x: tuple[float, float],
               world: ET.Element, track: float, radius: float, mu: float,
               collide: bool = True) -> None:
    """Add the ground profile extruded across the track to ``world``, under wheel centres from
    ``wheels_x[0]`` to ``wheels_x[1]``: a plane on flat ground, else one box per straight
    piece of the profile.

    Parameters
    ----------
    profile : (ndarray, ndarray)
        The ground polyline x, y (m), x increasing: the contact points of the planar
        wheel-centre path (:meth:`~rover_opt.export.mujoco_contact.PathTable.profile`).
    wheels_x : (float, float)
        The wheel centres' x range, m (the ground reaches beyond it by a wheel and 0.3 m).
    world : xml.etree.ElementTree.Element
        The ``worldbody`` element.
    track : float
        Left–right wheel distance, m.
    radius : float
        Wheel radius, m.
    mu : float
        Friction coefficient of the ground.
    collide : bool
        The wheels touch it (else it is drawn only: each wheel has its contact plane).
    """
    x_lo, x_hi = wheels_x[0] - 2 * radius - 0.3, wheels_x[1] + 2 * radius + 0.3
    width = track + 4 * radius + 0.4
    xp, yp = (np.asarray(v, dtype=float) for v in profile)
    inside = (xp > x_lo) & (xp < x_hi)
    xs = np.concatenate([[x_lo], xp[inside], [x_hi]])
    h = np.concatenate([[np.interp(x_lo, xp, yp)], yp[inside], [np.interp(x_hi, xp, yp)]])
    friction = fmt([mu, 0.0, 0.0])
    aff = "1" if collide else "0"
    if float(h.max() - h.min()) < 1e-9:
        ET.SubElement(world, "geom", name="ground", type="plane",
                      size=fmt([(x_hi - x_lo) / 2 + 1, width / 2 + 1, 0.1]),
                      pos=fmt([(x_lo + x_hi) / 2, 0, float(h[0])]), contype="0",
                      conaffinity=aff, condim="3", friction=friction, rgba="0.6 0.6 0.55 1")
        return
    # Boxes, one per straight piece of the profile (Douglas–Peucker within GROUND_TOL): a
    # sphere meets one or a few of them (a height field of the same resolution gave ~10
    # contacts per wheel and 25× the step time), and a convex corner is a box edge, about
    # which the wheel turns as on the planar model's envelope.
    keep = simplify(xs, h, GROUND_TOL)
    V = np.column_stack([xs[keep], h[keep]])
    n_seg = len(V) - 1
    d = np.diff(V, axis=0)
    L = np.hypot(d[:, 0], d[:, 1])
    phi = np.arctan2(d[:, 1], d[:, 0])
    for i in range(n_seg):
        a, b = V[i], V[i + 1]
        seg = float(L[i])
        nrm = np.array([-math.sin(phi[i]), math.cos(phi[i])])
        c = 0.5 * (a + b) - nrm * GROUND_DEPTH
        ET.SubElement(world, "geom", name=f"ground_{i}", type="box",
                      size=fmt([seg / 2, width / 2, GROUND_DEPTH]),
                      pos=fmt([c[0], 0.0, c[1]]), quat=fmt(quat_y(float(phi[i]))),
                      contype="0", conaffinity=aff, condim="3", friction=friction,
                      rgba="0.6 0.6 0.55 1")


def plane_pose(ground: np.ndarray, normal: np.ndarray, y: Any) -> tuple[Any, Any]:
    """Position and quaternion of a contact plane's box whose top face passes through the
    ground point with the given normal (one plane, or one per row).

    Parameters
    ----------
    ground : ndarray (2,) or (k, 2)
        Ground point (MuJoCo x, z), m.
    normal : ndarray (2,) or (k, 2)
        Unit normal there, out of the ground.
    y : float or ndarray (k,)
        Lateral position, m.

    Returns
    -------
    pos, quat : ndarray (3,) and (4,), or (k, 3) and (k, 4)
    """
    g, n = np.asarray(ground, dtype=float), np.asarray(normal, dtype=float)
    c = g - GROUND_DEPTH * n
    # The box's x axis along the tangent (n_z, −n_x), its z axis along the normal: the planar
    # angle φ = atan2(−n_x, n_z), quaternion [cos φ/2, 0, −sin φ/2, 0] (quat_y).
    half = 0.5 * np.arctan2(-n[..., 0], n[..., 1])
    y = np.broadcast_to(np.asarray(y, dtype=float), half.shape)
    pos = np.stack([c[..., 0], y, c[..., 1]], axis=-1)
    zero = np.zeros_like(half)
    quat = np.stack([np.cos(half), zero, -np.sin(half), zero], axis=-1)
    return pos, quat


def add_contact_planes(mj: ET.Element, world: ET.Element, table: Any,
                       wheels: list[tuple[str, str, float]], centres: list[np.ndarray],
                       radius: float, mu: float, solref: tuple[float, float]) -> None:
    """A contact plane per physical wheel (a box on a mocap body that only that wheel touches,
    through an explicit contact pair), tangent to the ground under the wheel's start position.

    Parameters
    ----------
    mj, world : xml.etree.ElementTree.Element
        The ``mujoco`` and ``worldbody`` elements.
    table : PathTable
        The planar wheel-centre path (:mod:`rover_opt.export.mujoco_contact`).
    wheels : list of (str, str, float)
        Each physical wheel's body, tyre geom and lateral position (m).
    centres : list of ndarray (2,)
        Their centres at the start pose, m.
    radius : float
        Wheel radius, m.
    mu : float
        Friction coefficient.
    solref : (float, float)
        MuJoCo's contact time constant (s) and damping ratio (a tyre overrides them).
    """
    _, g, nrm, _ = table.project(np.array(centres))
    pairs = ET.SubElement(mj, "contact")
    for k, (body, geom, y) in enumerate(wheels):
        pos, quat = plane_pose(g[k], nrm[k], y)
        b = ET.SubElement(world, "body", name=f"contact_{body}", mocap="true",
                          pos=fmt(pos.tolist()), quat=fmt(quat.tolist()))
        ET.SubElement(b, "geom", name=f"plane_{body}", type="box",
                      size=fmt([2 * radius, 2 * radius, GROUND_DEPTH]), contype="0",
                      conaffinity="0", group="3", rgba="0.9 0.6 0.2 0.3")
        ET.SubElement(pairs, "pair", geom1=geom, geom2=f"plane_{body}", condim="3",
                      friction=fmt([mu, mu, 0.005, 0.0001, 0.0001]), solref=fmt(solref))


def simplify(x: np.ndarray, y: np.ndarray, tol: float) -> np.ndarray:
    """The vertices of a polyline that keep every dropped one within ``tol`` of it
    (Douglas–Peucker).

    Parameters
    ----------
    x, y : ndarray (n,)
        The polyline, m.
    tol : float
        Largest distance of a dropped vertex from the kept polyline, m.

    Returns
    -------
    ndarray of int
        Indices of the kept vertices, increasing, the first and the last included.
    """
    keep = np.zeros(len(x), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(x) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        dx, dy = x[j] - x[i], y[j] - y[i]
        L = math.hypot(dx, dy)
        dist = np.abs(dy * (x[i + 1:j] - x[i]) - dx * (y[i + 1:j] - y[i])) / L
        k = int(np.argmax(dist))
        if dist[k] > tol:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return np.flatnonzero(keep)
