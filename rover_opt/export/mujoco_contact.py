"""The wheel–ground contact of the MuJoCo model: the ground the planar model rolls on, and the
tyre (docs/model.md §13.1).

The planar model's wheel centre moves on a path (:mod:`rover_opt.ground.path`) and touches the
ground at O − r·n̂ with the path's normal n̂; at speed that path is the smoothed envelope, which
rounds a sharp step within the terrain's ``smoothing``. :class:`PathTable` samples that path;
its ground points are the rounded ground both sides then share. :meth:`PathTable.project`
finds where a MuJoCo wheel centre is along it, which places each wheel's contact plane (the
tangent of the rounded ground under that wheel) and locates the rover for the feed-forward.

:func:`tyre_contact` turns a tyre's stiffness and damping into MuJoCo's direct contact
parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from rover_opt.rover.description import Tyre
from rover_opt.rover.dynamics import RoverModel

PATH_STEP = 5e-4         # m of path parameter between samples of the wheel-centre path
#: MuJoCo's impedance d of a tyre contact (solimp's d0 = d_width): the contact force is then
#: K·δ + C·δ̇ + d/((1−d)·D)·δ̈ (D the contact's inverse-mass estimate): a small d keeps that
#: added mass small; 0.3 makes it 0.43 of the wheel's own and keeps friction stiff (measured).
TYRE_IMPEDANCE = 0.3
WINDOW = 40              # samples searched either side of a wheel's last place (±2 cm)


@dataclass(frozen=True)
class PathTable:
    """The planar wheel-centre path sampled along its parameter.

    Attributes
    ----------
    s : ndarray (n,)
        Path parameter (the contact abscissa on an offset path, σ on an envelope path), m.
    O : ndarray (n, 2)
        Wheel centre, m.
    normal : ndarray (n, 2)
        Unit normal of the path (out of the ground).
    radius : float
        Wheel radius, m.
    """

    s: np.ndarray
    O: np.ndarray
    normal: np.ndarray
    radius: float

    @property
    def ground(self) -> np.ndarray:
        """The contact points O − r·n̂ (n, 2): the ground the planar model rolls on, m."""
        return self.O - self.radius * self.normal

    def profile(self, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """The ground polyline, x increasing (points that step back by less than ``tol`` m,
        the smoothed path's µm wiggles at a corner, are dropped).

        Returns
        -------
        x, y : ndarray
            m.
        """
        g = self.ground
        keep = [0]
        for i in range(1, len(g)):
            if g[i, 0] > g[keep[-1], 0] + tol or (abs(g[i, 0] - g[keep[-1], 0]) <= tol
                                                  and abs(g[i, 1] - g[keep[-1], 1]) > tol):
                keep.append(i)
        k = np.array(keep)
        return g[k, 0], g[k, 1]

    def project(self, c: np.ndarray, hint: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The nearest points of the path to wheel centres.

        Parameters
        ----------
        c : ndarray (k, 2)
            Wheel centres in the plane (MuJoCo x, z), m.
        hint : ndarray (k,) of int, optional
            Each wheel's last sample index: only ±:data:`WINDOW` samples about it are searched
            (None: the whole path; a wheel found at the window's edge is searched again over
            the whole path).

        Returns
        -------
        s : ndarray (k,)
            Path parameter of the nearest point, m.
        ground : ndarray (k, 2)
            Ground point under it, O − r·n̂, m.
        normal : ndarray (k, 2)
            The path's unit normal there.
        index : ndarray (k,) of int
            Sample index (the next call's hint).
        """
        c = np.atleast_2d(np.asarray(c, dtype=float))
        n = len(self.s)
        if hint is None:
            i = np.argmin(((self.O[None, :, :] - c[:, None, :]) ** 2).sum(-1), axis=1)
        else:
            off = np.arange(-WINDOW, WINDOW + 1)
            idx = np.clip(np.asarray(hint)[:, None] + off[None, :], 0, n - 1)
            d2 = ((self.O[idx] - c[:, None, :]) ** 2).sum(-1)
            k = np.argmin(d2, axis=1)
            i = idx[np.arange(len(c)), k]
            lost = ((k == 0) | (k == 2 * WINDOW)) & (i > 0) & (i < n - 1)
            if lost.any():  # moved beyond the window (a first call after a jump)
                i[lost] = np.argmin(((self.O[None, :, :] - c[lost][:, None, :]) ** 2).sum(-1),
                                    axis=1)
        # The nearest point on the two chords about the nearest sample.
        best_t = np.zeros(len(c))
        best_j = np.minimum(i, n - 2)
        best_d = np.full(len(c), np.inf)
        for j in (np.maximum(i - 1, 0), np.minimum(i, n - 2)):
            a, b = self.O[j], self.O[j + 1]
            ab = b - a
            t = np.clip(((c - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-300), 0, 1)
            dist = (((a + t[:, None] * ab) - c) ** 2).sum(1)
            better = dist < best_d
            best_d = np.where(better, dist, best_d)
            best_t = np.where(better, t, best_t)
            best_j = np.where(better, j, best_j)
        j, t = best_j, best_t[:, None]
        s = self.s[j] + best_t * (self.s[j + 1] - self.s[j])
        O = self.O[j] + t * (self.O[j + 1] - self.O[j])
        nr = self.normal[j] + t * (self.normal[j + 1] - self.normal[j])
        nr /= np.linalg.norm(nr, axis=1)[:, None]
        return s, O - self.radius * nr, nr, i


def path_table(model: RoverModel, theta: np.ndarray, s_range: tuple[float, float],
               step: float = PATH_STEP) -> PathTable:
    """Sample the planar model's wheel-centre path (the one the Kane terms and the forward
    and inverse runs use: on a sharp step the smoothed envelope).

    Parameters
    ----------
    model : RoverModel
    theta : ndarray
        Parameter values (the wheel radius).
    s_range : (float, float)
        Path parameters to cover, m.
    step : float
        Spacing of the samples, m.

    Returns
    -------
    PathTable
    """
    R = model.rover
    r = float(theta[R.parameter_names.index(R.wheel_radius)])
    s = ca.SX.sym("s")
    O, _, _, nrm = model.kin.path.at(s, r)
    f = ca.Function("centre_path", [s], [O, nrm])
    lo, hi = float(s_range[0]), float(s_range[1])
    S = np.linspace(lo, hi, int(math.ceil((hi - lo) / step)) + 1)
    Om, Nm = f.map(len(S))(S)
    Nm = np.asarray(Nm).T
    return PathTable(S, np.asarray(Om).T, Nm / np.linalg.norm(Nm, axis=1)[:, None], r)


def tyre_contact(tyre: Tyre, inverse_mass: float) -> tuple[list[float], list[float]]:
    """MuJoCo's contact parameters of a tyre on one wheel.

    MuJoCo's soft contact with a direct reference (solref = (−k, −b)) and a constant impedance
    d (solimp (d, d, …)) pushes with f = (aref − a)/R, aref = −k·d·pos − b·vel, R = (1−d)/d·D,
    D the contact's inverse-mass estimate (MuJoCo's ``efc_diagApprox``), and MuJoCo's k, b
    being −solref[0]/d², −solref[1]/d. For a penetration δ that is f = K·δ + C·δ̇ +
    d/((1−d)·D)·δ̈ with solref = (−K·D·(1−d), −C·D·(1−d)): at rest (δ̈ = 0) the wheel sinks by
    exactly N/K.

    Parameters
    ----------
    tyre : Tyre
        Stiffness (N/m) and damping (N·s/m).
    inverse_mass : float
        D of the wheel's contact normal, 1/kg.

    Returns
    -------
    solref, solimp : list of float
    """
    d = TYRE_IMPEDANCE
    scale = inverse_mass * (1 - d)
    return [-tyre.stiffness * scale, -tyre.damping * scale], [d, d, 0.001, 0.5, 2.0]
