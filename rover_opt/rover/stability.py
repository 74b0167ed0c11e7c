"""Static tip-over stability from the planar design (docs/model.md §19).

The planar model's pose gives each planar wheel's contact point and the centre of mass; the
physical wheels it stands for sit across the track: a wheel of ``count`` 1 on the centre line,
a pair at ±track/2. Frame: x forward, y up (the planar model's), z to the right (x × y); a
plane through the route tilted by α in the horizontal direction û = (cos ψ, 0, sin ψ) (ψ = 0:
downhill ahead, 90°: the right side lower) puts gravity along ĝ = −cos α·ŷ + sin α·û.

The support polygon is the convex hull of the contacts seen from above (its vertices in
order, edges between consecutive ones). About edge i from p_i with unit axis â_i, gravity's
moment per unit weight is  â_i·((c − p_i) × ĝ) = A_i·cos α + w_i·û·sin α  with
w_i = â_i × (c − p_i) and A_i = −w_i,y (edges oriented so that A_i > 0 when the centre of mass
is inside: restoring). The rover stands while every moment is positive; in direction ψ it tips
about edge i at tan α_i = A_i / (−w_i·û) (never if w_i·û ≥ 0), and over all directions the
least is atan(A_i / |w_i,xz|): on flat ground atan(d_i/h) with d_i the centre's horizontal
distance to the edge and h its height. The pose is held as the tilt grows: the linkage's
closure does not depend on the direction of gravity, only its loads do.

The force-angle measure (Papadopoulos & Rey, ICRA 1996) gives the margin for any net force,
gravity and the inertial force of the planar motion together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from rover_opt.core.errors import ConfigError
from rover_opt.core.util import quiet_stdout
from rover_opt.rover.dynamics import GRAVITY as GRAVITY_

if TYPE_CHECKING:
    from rover_opt.rover.dynamics import RoverModel

#: Directions of a polar sweep of the tip-over angle (ψ from 0 to 360°, exclusive).
POLAR_DIRECTIONS = 72


@dataclass(frozen=True)
class Support:
    """The rover's support at one pose.

    Attributes
    ----------
    points : ndarray (k, 3)
        Contact points of the physical wheels, m (x forward, y up, z right), in the order of
        ``wheels``.
    wheels : tuple of str
        The planar wheel each point belongs to, with ``-left``/``-right`` for a pair.
    hull : tuple of int
        Indices into ``points`` of the support polygon's vertices, in order (a restoring moment
        about each edge from ``hull[i]`` to ``hull[i+1]`` is positive).
    cg : ndarray (3,)
        Centre of mass, m.
    mass : float
        kg.
    """

    points: np.ndarray
    wheels: tuple[str, ...]
    hull: tuple[int, ...]
    cg: np.ndarray
    mass: float
    #: Per point, its planar wheel's index and side (−1 left, 0 centred, +1 right).
    origin: tuple[tuple[int, int], ...] = ()

    @property
    def edges(self) -> list[tuple[int, int]]:
        h = self.hull
        return [(h[i], h[(i + 1) % len(h)]) for i in range(len(h))]

    def edge_name(self, e: tuple[int, int]) -> str:
        return f"{self.wheels[e[0]]}/{self.wheels[e[1]]}"

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Per edge, A_i (m) and w_i (3,) of the module's formula: the moment of a unit weight
        about the edge is A_i·cos α + w_i·û·sin α."""
        A, W = [], []
        for a, b in self.edges:
            p, q = self.points[a], self.points[b]
            axis = (q - p) / np.linalg.norm(q - p)
            w = np.cross(axis, self.cg - p)
            A.append(-w[1])
            W.append(w)
        return np.asarray(A), np.asarray(W)

    def tipover_angle(self, psi: float) -> tuple[float, int]:
        """The steepest plane tilted in direction ``psi`` (rad) the rover stands on at this
        pose, rad (π/2: it never tips that way), and the edge it tips about (−1: none)."""
        A, W = self.moments()
        B = W @ np.array([math.cos(psi), 0.0, math.sin(psi)])
        # Tilting that way turns the moment down where B < 0: zero at tan α = A/(−B). An edge
        # already tipped over upright (A ≤ 0: the centre of mass outside) gives α ≤ 0.
        ang = np.where(B < 0, np.arctan2(A, -np.minimum(B, 0.0)), math.pi / 2)
        ang = np.where(A <= 0, np.arctan2(A, np.hypot(W[:, 0], W[:, 2])), ang)
        i = int(np.argmin(ang))
        return float(ang[i]), (i if ang[i] < math.pi / 2 else -1)

    def least_tipover_angle(self) -> tuple[float, int]:
        """The least tip-over angle over every direction, rad, and its edge."""
        A, W = self.moments()
        ang = np.arctan2(A, np.hypot(W[:, 0], W[:, 2]))
        i = int(np.argmin(ang))
        return float(ang[i]), i

    def force_angle(self, force: np.ndarray) -> tuple[float, int]:
        """Papadopoulos & Rey's force-angle stability margin β = min_i θ_i·|d_i|·|f_r| for the
        net force ``force`` (N, at the centre of mass, gravity and inertia together), N·m
        with θ in rad, and the edge where it is least. Negative: tipping about that edge."""
        f = np.asarray(force, float)
        fn = np.linalg.norm(f)
        best, where = math.inf, -1
        for i, (a, b) in enumerate(self.edges):
            p, q = self.points[a], self.points[b]
            ah = (q - p) / np.linalg.norm(q - p)
            P = np.eye(3) - np.outer(ah, ah)
            ln = P @ (q - self.cg)        # from the centre of mass to the axis, across it
            fi = P @ f                    # the force's part that can turn the rover about it
            lh, fh = ln / np.linalg.norm(ln), fi / np.linalg.norm(fi)
            theta = math.acos(float(np.clip(fh @ lh, -1.0, 1.0)))
            # Positive while the force's line passes inside the edge (on the centre's side
            # of the axis, turning the rover onto the ground): the sign of its moment.
            sign = 1.0 if float(np.cross(fh, lh) @ ah) > 0 else -1.0
            d = -ln + (ln @ fh) * fh      # the force line's least distance to the axis
            beta = sign * theta * float(np.linalg.norm(d)) * fn
            if beta < best:
                best, where = beta, i
        return best, where


def support(model: RoverModel, c: np.ndarray, theta: np.ndarray | None = None,
            track: float | None = None, lateral: float = 0.0) -> Support:
    """The support of the rover at coordinates ``c`` (parameters ``theta``; default the
    description's), with the pairs ``track`` apart (m; default ``three_d.track``) and the
    centre of mass ``lateral`` to the right of the centre line (m).

    Raises
    ------
    ConfigError
        No track (none given and no ``three_d.track``), a planar wheel standing for more than
        two physical ones, or fewer than three supports off one line.
    """
    th = model.theta0 if theta is None else np.asarray(theta, float)
    tr = _track(model, track)
    ground = np.asarray(model.kin.contact_fun(c=c, theta=th)["ground"], float)
    out = model.cg(c=c, theta=th)
    return _support(model, ground, np.asarray(out["cg"], float).ravel(), float(out["mass"]),
                    tr, lateral)


def rest_loads(model: RoverModel, C: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The planar normal forces (n, nw), N, at states ``C`` at rest with zero torques: the
    loads of gravity alone, exact on flat ground."""
    return np.array(model.evaluate_route(C, theta).Nx0, dtype=float)  # u = 0, τ = 0


def _track(model: RoverModel, track: float | None) -> float:
    R = model.rover
    tr = track if track is not None else R.three_d.track
    if tr is None:
        raise ConfigError(R.source, "three_d.track", "the left-right distance of the wheel "
                          "pairs is needed for the support polygon: add three_d: {track: M} "
                          "or give --track")
    if not (isinstance(tr, (int, float)) and math.isfinite(tr) and tr > 0):
        raise ConfigError(R.source, "three_d.track", f"must be > 0 m, got {tr!r}")
    return float(tr)


def _support(model: RoverModel, ground: np.ndarray, cg2: np.ndarray, mass: float,
             tr: float, lateral: float) -> Support:
    """The support from the planar contacts ``ground`` (2, nw) and centre of mass."""
    R = model.rover
    pts, names, origin = [], [], []
    for j, w in enumerate(R.wheels):
        x, y = ground[:, j]
        if model.counts[j] == 1:
            pts.append([x, y, 0.0])
            names.append(w.name)
            origin.append((j, 0))
        elif model.counts[j] == 2:
            pts += [[x, y, -tr / 2], [x, y, tr / 2]]
            names += [f"{w.name}-left", f"{w.name}-right"]
            origin += [(j, -1), (j, 1)]
        else:
            raise ConfigError(R.source, f"wheels[{j}].count", f"must be 1 (a wheel on the "
                              "centre line) or 2 (a pair across the track) for the support "
                              f"polygon, got {int(model.counts[j])} ({w.name})")
    P = np.asarray(pts)
    cg = np.array([cg2[0], cg2[1], float(lateral)])
    hull = _hull(P[:, [0, 2]])
    if len(hull) < 3:
        raise ConfigError(R.source, "wheels", "every wheel is on the centre line (count 1): "
                          "the supports lie on one line and the rover has no support polygon")
    s = Support(P, tuple(names), tuple(hull), cg, mass, tuple(origin))
    # Orient the edges so that a restoring moment is positive for a centre of mass inside.
    A, _ = s.moments()
    if np.sum(A) < 0:
        s = Support(P, tuple(names), tuple(reversed(hull)), cg, mass, tuple(origin))
    return s


def _hull(xz: np.ndarray) -> list[int]:
    """Indices of the convex hull of points (x, z), in order (Andrew's monotone chain),
    without collinear points."""
    order = sorted(range(len(xz)), key=lambda i: (xz[i, 0], xz[i, 1]))

    def cross(o: int, a: int, b: int) -> float:
        return float((xz[a, 0] - xz[o, 0]) * (xz[b, 1] - xz[o, 1])
                     - (xz[a, 1] - xz[o, 1]) * (xz[b, 0] - xz[o, 0]))

    lower: list[int] = []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 1e-12:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 1e-12:
            upper.pop()
        upper.append(i)
    return lower[:-1] + upper[:-1]


__all__ = ["POLAR_DIRECTIONS", "FreeSideSlope", "Support", "rest_loads", "side_slope_free",
           "support"]


# ---- the side slope with the suspension free ---------------------------------------------------

class FreeSideSlope:
    """The steepest side slope (deg, left and right) the rover stands on before a wheel of a
    pair lifts, its suspension free (docs/model.md §19.1), at any state of a model.

    Statics is linear in gravity: on a plane tilted sideways by α the planar loads N0_j
    (gravity in the plane) scale with cos α and are shared evenly by a pair, and the lateral
    part adds ∓ΔN_j·cos α to a pair's left and right wheel. ΔN does no work in any motion of
    the sided links (those the 3D model has one per side, :mod:`rover_opt.rover.links`) with
    the central ones held: Σ_j ΔN_j·δζ_j = 0 for every such motion (ζ_j: wheel j's lift off the
    ground; the closure linearized). It balances the roll moment, t·Σ_j ΔN_j = W·(h·tan α ± e)
    for a centre of mass h above the loaded contacts and e to the right of the centre line. A
    wheel lifts when |ΔN_j| reaches N0_j/2, so the steepest slope is a linear programme:
    tan α = (t·max Σ ΔN_j / W ∓ e)/h over the ΔN that do no work with |ΔN_j| ≤ N0_j/2.
    """

    def __init__(self, model: RoverModel, track: float | None = None, lateral: float = 0.0):
        from rover_opt.rover.links import mark_sides, rigid_links

        R, kin = model.rover, model.kin
        self.model, self.track, self.lateral = model, _track(model, track), float(lateral)
        links, _, _ = rigid_links(model)
        root = R.wheels[R.root_index].carrier
        mark_sides(model, links, root)
        diff = R.three_d.differential
        sided = {k for k, lk in links.items() if lk.sided or (diff is not None and k == root)}
        nw, n_z = model.nw, kin.nc + model.nw
        fixed = [nw + i for i, a in enumerate(R.angles) if a not in sided]
        if diff is None:  # the root is central: its wheel stays put
            fixed += [R.root_index, kin.nc + R.root_index]
        self.fixed = np.eye(n_z)[fixed] if fixed else np.zeros((0, n_z))
        self.diff_jac = None
        if diff is not None:  # the differential's pivot, on the central body, stays put
            S = kin.sym
            self.diff_jac = ca.Function("diff_pivot", [S.c, S.zeta, S.theta],
                                        [ca.jacobian(S.points[diff], ca.vertcat(S.c, S.zeta))])
        self.pairs = [j for j in range(nw) if model.counts[j] == 2]
        self._lp: dict[int, Any] = {}

    def _a_matrix(self, c: Any, theta: Any) -> Any:
        """The constraint matrix of the sided motions at coordinates ``c`` (numbers or SX):
        the linearized closure in δz = (δc, δζ), the central coordinates held."""
        kin, nw = self.model.kin, self.model.nw
        lib = ca if isinstance(c, ca.SX) or isinstance(theta, ca.SX) else None
        if lib is None:
            return self.matrices(np.asarray(c, float)[None], theta)[0]
        cl = kin.closure(c=c, theta=theta)
        cols = [None] * kin.nc
        for k, i in enumerate(kin.unknown):
            cols[i] = cl["phi_p"][:, k]
        cols[kin.ref] = cl["phi_s"]
        rows = [ca.horzcat(*cols, cl["phi_zeta"]), ca.DM(self.fixed)]
        if self.diff_jac is not None:
            rows.append(self.diff_jac(c, ca.DM.zeros(nw), theta))
        return ca.vertcat(*rows)

    def independent_rows(self, c0: np.ndarray) -> list[int]:
        """Rows of the constraint matrix independent at the state ``c0`` (greedily): what
        the NLP's multipliers of the sided motions stand for."""
        A0 = self._a_matrix(c0, self.model.theta0)
        rows: list[int] = []
        for i in range(A0.shape[0]):
            if np.linalg.matrix_rank(A0[rows + [i]], tol=1e-9) > len(rows):
                rows.append(i)
        return rows

    def matrix_function(self, rows: list[int]) -> ca.Function:
        """``(c, theta) -> A`` (the ``rows`` of the constraint matrix), symbolic, for the NLP."""
        kin = self.model.kin
        c, th = ca.SX.sym("c", kin.nc), ca.SX.sym("theta", len(self.model.theta0))
        return ca.Function("side_constraints", [c, th], [self._a_matrix(c, th)[rows, :]],
                           ["c", "theta"], ["A"])

    def matrices(self, C: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """The constraint matrices (n, rows, nc + nw) at states ``C`` (n, nc): one mapped
        closure call."""
        kin, nw = self.model.kin, self.model.nw
        n, nc = len(C), kin.nc
        cl = kin.closure.map(n)(c=C.T, theta=theta)
        phi_p = np.asarray(cl["phi_p"], float)
        rows = phi_p.shape[0]
        J = np.zeros((n, rows, nc))
        J[:, :, kin.unknown] = phi_p.reshape(rows, n, len(kin.unknown)).transpose(1, 0, 2)
        J[:, :, kin.ref] = np.asarray(cl["phi_s"], float).T
        zeta = np.asarray(cl["phi_zeta"], float).reshape(rows, n, nw).transpose(1, 0, 2)
        parts = [np.concatenate([J, zeta], axis=2),
                 np.broadcast_to(self.fixed, (n,) + self.fixed.shape)]
        if self.diff_jac is not None:
            dj = np.asarray(self.diff_jac.map(n)(C.T, np.zeros((nw, n)), theta), float)
            parts.append(dj.reshape(dj.shape[0], n, nc + nw).transpose(1, 0, 2))
        return np.concatenate(parts, axis=1)

    def works(self, C: np.ndarray, theta: np.ndarray) -> list[np.ndarray]:
        """:meth:`work` at every state ``C``: the null spaces by one stacked SVD."""
        _, sv, Vt = np.linalg.svd(self.matrices(C, theta))
        rank = np.sum(sv > 1e-9 * np.maximum(sv.max(axis=1, keepdims=True), 1.0), axis=1)
        sel = self.model.kin.nc + np.array(self.pairs, dtype=int)
        return [Vt[i, rank[i]:][:, sel] for i in range(len(C))]

    def work(self, c: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """(n_motions, n_pairs): each sided motion's lift of each pair at ``c`` (numeric)."""
        return self.works(np.asarray(c, float)[None], theta)[0]

    def slopes(self, share: Any, weight: Any, h: Any) -> tuple[Any, Any]:
        """Left and right side slopes (deg) for the pairs' largest roll share Σ ΔN (N), the
        weight (N) and the centre of mass's height h over the loaded contacts (m): numbers
        or arrays."""
        s = self.track * share / weight
        return (np.degrees(np.arctan2(s + self.lateral, h)),
                np.degrees(np.arctan2(s - self.lateral, h)))

    @staticmethod
    def height(cg_y: Any, N0: np.ndarray, ground_y: np.ndarray) -> Any:
        """The centre of mass's height over the contacts weighted by the loads ``N0``, m
        (the last axis is the wheels')."""
        return cg_y - np.sum(N0 * ground_y, axis=-1) / np.maximum(N0.sum(axis=-1), 1e-12)

    def at(self, c: np.ndarray, theta: np.ndarray, N0: np.ndarray) -> tuple[float, float]:
        """Left and right side slopes (deg) at coordinates ``c`` with the planar normal
        forces ``N0`` (N per planar wheel, gravity in the plane)."""
        m, kin = self.model, self.model.kin
        work = self.work(c, theta)  # the motions of the sided links with the central held
        N0 = np.asarray(N0, float)
        out = m.cg(c=c, theta=theta)
        W = GRAVITY_ * float(out["mass"])
        ground = np.asarray(kin.contact_fun(c=c, theta=theta)["ground"], float)
        h = self.height(float(np.asarray(out["cg"]).ravel()[1]), N0, ground[1])
        left, right = self.slopes(self._max_roll_share(work, np.maximum(N0[self.pairs], 0.0)
                                                       / 2), W, h)
        return float(left), float(right)

    def _max_roll_share(self, work: np.ndarray, cap: np.ndarray) -> float:
        """max Σ ΔN over work·ΔN = 0, |ΔN_j| ≤ cap_j (N): a small LP (HiGHS)."""
        n = len(cap)
        if n == 0:
            return 0.0
        k = max(work.shape[0], 1)
        if k not in self._lp:
            with quiet_stdout():
                self._lp[k] = ca.conic("roll", "highs", {"a": ca.Sparsity.dense(k, n)},
                                       {"highs": {"output_flag": False},
                                        "error_on_fail": False})
        A = work if work.shape[0] else np.zeros((1, n))
        sol = self._lp[k](g=-np.ones(n), a=A, lba=np.zeros(k), uba=np.zeros(k), lbx=-cap,
                          ubx=cap)
        return float(-sol["cost"])


def side_slope_free(model: RoverModel, c: np.ndarray, theta: np.ndarray | None = None,
                    track: float | None = None, lateral: float = 0.0,
                    N0: np.ndarray | None = None) -> dict[str, float]:
    """:class:`FreeSideSlope` at one state (``N0``, N per planar wheel: default the planar
    loads at rest with zero torques, exact on flat ground)."""
    th = model.theta0 if theta is None else np.asarray(theta, float)
    if N0 is None:
        N0 = rest_loads(model, np.asarray(c, float)[None, :], th)[0]
    left, right = FreeSideSlope(model, track, lateral).at(c, th, N0)
    return {"left_deg": left, "right_deg": right}
