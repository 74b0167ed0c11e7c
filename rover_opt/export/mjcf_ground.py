"""The ground of the MuJoCo model, and the MJCF attribute text it shares with the rover's
bodies (docs/model.md §13).

The ground is the terrain's profile extruded across the track: a plane when flat, else one
box per straight piece of the profile (within :data:`GROUND_TOL`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

from rover_opt.ground.terrain import Terrain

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


def add_ground(terrain: Terrain, wheels_x: tuple[float, float], world: ET.Element,
               track: float, radius: float, mu: float, step: float = GROUND_STEP) -> None:
    """Add the terrain extruded across the track to ``world``, under wheel centres from
    ``wheels_x[0]`` to ``wheels_x[1]``: a plane on flat ground, else one box per straight
    piece of the profile.

    Parameters
    ----------
    terrain : Terrain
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
    step : float
        Spacing of the profile's samples along x, m.
    """
    x_lo, x_hi = wheels_x[0] - 2 * radius - 0.3, wheels_x[1] + 2 * radius + 0.3
    width = track + 4 * radius + 0.4
    n = int(math.ceil((x_hi - x_lo) / step)) + 1
    xs = np.linspace(x_lo, x_hi, n)
    h = terrain.heights(xs)
    friction = fmt([mu, 0.0, 0.0])
    if float(h.max() - h.min()) < 1e-9:
        ET.SubElement(world, "geom", name="ground", type="plane",
                      size=fmt([(x_hi - x_lo) / 2 + 1, width / 2 + 1, 0.1]),
                      pos=fmt([(x_lo + x_hi) / 2, 0, float(h[0])]), contype="0",
                      conaffinity="1", condim="3", friction=friction, rgba="0.6 0.6 0.55 1")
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
                      contype="0", conaffinity="1", condim="3", friction=friction,
                      rgba="0.6 0.6 0.55 1")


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
