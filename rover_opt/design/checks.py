"""The geometric checks of a design (docs/model.md §8), each defined once.

A check measures a quantity of an assembled state and compares it with a limit: the row
``g(c, θ, limit) ≥ 0`` holds exactly when ``sense·(measure − limit) ≥ 0`` (usually ``g`` is
that difference; the wheel gap uses squared distances, which keep the NLP free of square
roots). One CasADi function, ``checks(c, theta, limit) -> g, measure``, serves the design
NLP (per node, with the backed-off limits) and the verifier (mapped over the fine grid, with
the study's limits), so that the two cannot disagree and a new check is one edit here.
Which points and wheels are checked comes from the rover description's ``checks`` and
``links`` blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from rover_opt.core.expr import evaluate

if TYPE_CHECKING:
    from rover_opt.design.limits import Limits
    from rover_opt.rover.dynamics import RoverModel

VIOLATION_TOL = 1e-6  # m (or the sine of an angle): what the verifier tolerates


@dataclass(frozen=True)
class CheckRow:
    """One row of the checks.

    Attributes
    ----------
    name : str
        How diagnostics name the row, e.g. ``clearance P_m``.
    kind : str
        The field of :class:`~rover_opt.design.limits.Limits` the measure is compared with:
        clearance, wheel_gap, transmission_deg, spring_min, spring_max, spring_part,
        max_length, max_height or side_slope_locked_deg.
    sense : int
        +1: the measure must be at least the limit; −1: at most.
    unit : str
        Unit of the measure ('m', or '1' for the sine of the transmission angle).
    subject : str
        What is measured: a point, a joint, a spring or a wheel pair ``a-b``.
    """

    name: str
    kind: str
    sense: int
    unit: str
    subject: str


@dataclass(frozen=True)
class ReferencePose:
    """What the checks take from the reference design's pose at the start of the route.

    Attributes
    ----------
    branch : dict
        Sign of the transmission cross product at each checked joint: the assembly branch
        the transmission check holds the linkage on.
    rear, front : str
        The rearmost and frontmost wheels (by position, not by the order they are listed
        in): the envelope length is measured between them.
    """

    branch: dict[str, float]
    rear: str
    front: str
    #: The support polygon's edges that a side slope tips the rover about: per edge its two
    #: supports, each (planar wheel index, side −1/0/+1), and the side (−1 left, +1 right)
    #: whose tilt turns its moment down. Empty for a rover without three_d.track.
    side_edges: tuple[tuple[tuple[int, int], tuple[int, int], int], ...] = ()


def reference_pose(model: RoverModel, c: np.ndarray, theta: np.ndarray) -> ReferencePose:
    """The :class:`ReferencePose` of an assembled state."""
    from rover_opt.rover.stability import support

    R = model.rover
    P = model.kin.positions(c, theta)
    branch = {}
    for a, j, b in R.checks.transmission:
        u1, u2 = P[a] - P[j], P[b] - P[j]
        branch[j] = float(np.sign(u1[0] * u2[1] - u1[1] * u2[0]))
    x = {w.name: P[w.centre][0] for w in R.wheels}
    edges = []
    if R.three_d.track is not None and all(n in (1, 2) for n in model.counts):
        s = support(model, c, theta)
        _, W = s.moments()
        for (a, b), w in zip(s.edges, W, strict=True):
            for side in (-1, 1):
                if side * w[2] < 0:  # tilting to that side turns this edge's moment down
                    edges.append((s.origin[a], s.origin[b], side))
    return ReferencePose(branch, min(x, key=x.get), max(x, key=x.get), tuple(edges))


class GeometricChecks:
    """All geometric checks of a rover on its terrain, as one CasADi function.

    Parameters
    ----------
    model : RoverModel
    pose : ReferencePose
        Branch and extreme wheels of the reference design (:func:`reference_pose`).

    Attributes
    ----------
    rows : tuple of CheckRow
    function : casadi.Function
        ``(c, theta, limit) -> (g, measure)``, one entry per row; ``limit`` from
        :meth:`limit_vector`.
    """

    def __init__(self, model: RoverModel, pose: ReferencePose):
        R, kin = model.rover, model.kin
        self.model, self.pose = model, pose
        branch = pose.branch
        c = ca.SX.sym("c", kin.nc)
        theta = ca.SX.sym("theta", len(model.theta0))
        P = kin.points_fun(c=c, theta=theta)["P"]
        at = {p: P[:, i] for i, p in enumerate(kin.point_names)}
        r = theta[R.parameter_names.index(R.wheel_radius)]
        rows: list[CheckRow] = []
        meas: list[Any] = []
        rowg: list[Any] = []  # g as a function of the row's limit (None: sense·(measure − limit))

        def add(name: str, kind: str, sense: int, unit: str, subject: str, measure: Any,
                g: Any = None) -> None:
            rows.append(CheckRow(name, kind, sense, unit, subject))
            meas.append(measure)
            rowg.append(g)

        def height(p: str) -> Any:
            """Height of point p above the ground directly under it, m."""
            return at[p][1] - model.terrain.y(at[p][0])

        for p in R.checks.clearance_points:
            add(f"clearance {p}", "clearance", 1, "m", p, height(p))
        centre = {w.name: at[w.centre] for w in R.wheels}
        for a, b in R.checks.same_track:
            d = centre[a] - centre[b]
            add(f"wheel gap {a}-{b}", "wheel_gap", 1, "m", f"{a}-{b}", ca.norm_2(d) - 2 * r,
                lambda gap, d=d: ca.dot(d, d) - (2 * r + gap) ** 2)
        for a, j, b in R.checks.transmission:
            u1, u2 = at[a] - at[j], at[b] - at[j]
            sine = (u1[0] * u2[1] - u1[1] * u2[0]) / (ca.norm_2(u1) * ca.norm_2(u2))
            add(f"transmission angle at {j}", "transmission_deg", 1, "1", j,
                branch[j] * sine)
        env = {nm: theta[i] for i, nm in enumerate(R.parameter_names)}
        for sp in R.springs:
            length = ca.norm_2(at[sp.b] - at[sp.a])
            add(f"spring {sp.name} stroke (min)", "spring_min", 1, "m", sp.name, length)
            add(f"spring {sp.name} stroke (max)", "spring_max", -1, "m", sp.name, length)
            # The part's limits (docs/model.md §17.2): the measure is the excess over the
            # part's capacity cap (≤ 0 within it); the row cap − q − (1 − share)·max(cap, floor)
            # ≥ 0 backs it off by the share (1 in the re-run), by at least (1 − share)·floor
            # where the capacity is 0 (a spring that must not extend).
            k, l0, F_i = (evaluate(e, env) for e in (sp.stiffness, sp.free_length,
                                                      sp.initial_tension))
            stretch = length - l0
            part = sp.part
            for key, label, q, unit, floor in (
                    ("max_extension", "extension", stretch, "m", 0.1 * l0),
                    ("max_compression", "compression", -stretch, "m", 0.1 * l0),
                    ("max_force", "force (pull)", F_i + k * stretch, "N", 1.0),
                    ("max_force", "force (push)", -(F_i + k * stretch), "N", 1.0)):
                cap_e = getattr(part, key)
                if cap_e is None:
                    continue
                cap = evaluate(cap_e, env)
                add(f"spring {sp.name} {label}", "spring_part", -1, unit, sp.name, q - cap,
                    lambda share, q=q, cap=cap, floor=floor:
                    cap - q - (1 - share) * ca.fmax(cap, floor))
        # Between the extreme wheels of the reference pose, whatever order they are listed in
        # (the verifier also checks that they stay the extremes along the route). One row,
        # not one per pair: inactive rows would still steer Ipopt's barrier path.
        pair = f"{pose.front}-{pose.rear}"
        add(f"envelope length {pair}", "max_length", -1, "m", pair,
            centre[pose.front][0] - centre[pose.rear][0] + 2 * r)
        for p in sorted({p for ln in R.links for p in ln}):
            add(f"envelope height {p}", "max_height", -1, "m", p, height(p))
        # Side slope, the suspension locked (docs/model.md §19): about each edge of the
        # reference pose's support that a side tilt turns down, the tip-over angle
        # atan2(A, −B) (the measure, deg) and the row A·cos α0 + B·sin α0 ≥ 0 (per unit
        # weight, m: smooth, no angle).
        if pose.side_edges:
            ground = kin.contact_fun(c=c, theta=theta)["ground"]
            cg2 = model.cg(c=c, theta=theta)["cg"]
            cg = ca.vertcat(cg2[0], cg2[1], 0)
            half = float(R.three_d.track) / 2
            names = R.wheel_names

            def pt(o: tuple[int, int]) -> Any:
                return ca.vertcat(ground[0, o[0]], ground[1, o[0]], o[1] * half)

            def label(o: tuple[int, int]) -> str:
                return names[o[0]] + {-1: "-left", 0: "", 1: "-right"}[o[1]]

            for a, b, side in pose.side_edges:
                p, q = pt(a), pt(b)
                axis = (q - p) / ca.norm_2(q - p)
                w = ca.cross(axis, cg - p)
                A_, B_ = -w[1], side * w[2]
                sub = f"{label(a)}/{label(b)}"
                add(f"side slope (locked) {'left' if side < 0 else 'right'} about {sub}",
                    "side_slope_locked_deg", 1, "deg", sub, ca.atan2(A_, -B_) * 180 / math.pi,
                    lambda lim_deg, A_=A_, B_=B_: A_ * ca.cos(lim_deg * math.pi / 180)
                    + B_ * ca.sin(lim_deg * math.pi / 180))
        self.rows = tuple(rows)
        lim = ca.SX.sym("limit", len(rows))
        measure = ca.vertcat(*meas) if meas else ca.SX(0, 1)
        g = ca.vertcat(*[rw.sense * (m - lim[i]) if gf is None else gf(lim[i])
                         for i, (rw, m, gf) in enumerate(zip(rows, meas, rowg, strict=True))]) \
            if rows else ca.SX(0, 1)
        self.function = ca.Function("checks", [c, theta, lim], [g, measure],
                                    ["c", "theta", "limit"], ["g", "measure"], model.kin.cse)

    # ---- limits --------------------------------------------------------------------------------
    def limit_vector(self, limits: Limits) -> np.ndarray:
        """Each row's limit in the unit of its measure (NaN where the check is off)."""
        out = np.full(len(self.rows), np.nan)
        for i, row in enumerate(self.rows):
            v = getattr(limits, row.kind)
            if v is not None:
                out[i] = math.sin(math.radians(v)) if row.kind == "transmission_deg" else v
        return out

    def enabled(self, limits: Limits) -> list[int]:
        """Indices of the rows whose limit is set."""
        return [i for i, v in enumerate(self.limit_vector(limits)) if not math.isnan(v)]

    # ---- numeric evaluation along a route --------------------------------------------------------
    def evaluate(self, C: np.ndarray, theta: np.ndarray, limits: Limits
                 ) -> tuple[np.ndarray, np.ndarray]:
        """``g`` and ``measure`` at the states ``C`` (n, nc): two arrays (n, rows); ``g`` is
        meaningful for the enabled rows only."""
        lim = np.nan_to_num(self.limit_vector(limits))
        out = self.function.map(len(C))(c=C.T, theta=theta, limit=lim)
        return np.asarray(out["g"]).T.reshape(len(C), -1), \
            np.asarray(out["measure"]).T.reshape(len(C), -1)

    def margins(self, measure: np.ndarray, limits: Limits) -> np.ndarray:
        """sense·(measure − limit) per state and row, in the measure's unit (NaN where off):
        how far each check is from its limit, negative where violated (a spring part's rows:
        the part's capacity less what is asked of it)."""
        sense = np.array([rw.sense for rw in self.rows], dtype=float)
        lim = self.limit_vector(limits)
        part = np.array([rw.kind == "spring_part" for rw in self.rows])
        lim[part & ~np.isnan(lim)] = 0.0  # the measure is already the excess over capacity
        return sense * (measure - lim)

    def violations(self, xs: np.ndarray, measure: np.ndarray, limits: Limits,
                   ref_name: str = "x_ref") -> list[str]:
        """One message per enabled row that is violated somewhere, at its worst state."""
        lim = self.limit_vector(limits)
        margin = self.margins(measure, limits)
        out = []
        for i in self.enabled(limits):
            k = int(np.argmin(margin[:, i]))
            if margin[k, i] < -VIOLATION_TOL:
                row = self.rows[i]
                if row.kind == "spring_part":
                    out.append(f"{ref_name}={xs[k]:.3f} m: {row.name} exceeds the spring part's "
                               f"limit by {measure[k, i]:.4g} {row.unit}")
                    continue
                op = "<" if row.sense > 0 else ">"
                out.append(f"{ref_name}={xs[k]:.3f} m: {row.name} {_show(row, measure[k, i])} "
                           f"{op} {_show(row, lim[i])}")
        return out

    def envelope_extent(self, C: np.ndarray, theta: np.ndarray
                        ) -> tuple[np.ndarray, list[str], list[str]]:
        """The true length of the rover over the wheels at states ``C``: max_i x_i − min_j x_j
        + 2r of the wheel centres (m), with the rearmost and frontmost wheel per state. The NLP's
        row measures between the reference pose's extreme wheels; this says whether another
        wheel ever gets further out."""
        R, kin = self.model.rover, self.model.kin
        P = np.asarray(kin.points_fun.map(len(C))(c=C.T, theta=theta)["P"])
        npt = len(kin.point_names)
        x = np.array([P[0, kin.point_names.index(w.centre)::npt] for w in R.wheels])
        r = float(theta[R.parameter_names.index(R.wheel_radius)])
        names = R.wheel_names
        return (x.max(axis=0) - x.min(axis=0) + 2 * r, [names[k] for k in x.argmin(axis=0)],
                [names[k] for k in x.argmax(axis=0)])

    def envelope_violations(self, xs: np.ndarray, extent: tuple, limits: Limits,
                            ref_name: str = "x_ref") -> list[str]:
        """A message where the rover's true length (``extent``, from :meth:`envelope_extent`)
        exceeds the length limit between other wheels than the row's (which is checked by
        :meth:`violations`)."""
        if limits.max_length is None:
            return []
        length, rear, front = extent
        bad = [i for i in range(len(length)) if length[i] > limits.max_length + VIOLATION_TOL
               and (rear[i], front[i]) != (self.pose.rear, self.pose.front)]
        if not bad:
            return []
        i = max(bad, key=lambda k: length[k])
        return [f"{ref_name}={xs[i]:.3f} m: envelope length {front[i]}-{rear[i]} "
                f"{length[i]:.4g} m > {limits.max_length:.4g} m (the wheels furthest out are "
                f"not those of the reference pose)"]

    def series(self, measure: np.ndarray) -> dict[str, np.ndarray]:
        """Per-state columns for reports: clearance_<p> (m), transmission_<j>_deg (deg, negative
        once the linkage left its branch), spring_<name>_length (m) and envelope_height (m, the
        largest over the link points; the length is :meth:`envelope_extent`)."""
        cols: dict[str, np.ndarray] = {}
        height = []
        for i, row in enumerate(self.rows):
            m = measure[:, i]
            if row.kind == "clearance":
                cols[f"clearance_{row.subject}"] = m
            elif row.kind == "transmission_deg":
                cols[f"transmission_{row.subject}_deg"] = _degrees(m)
            elif row.kind == "spring_min":
                cols[f"spring_{row.subject}_length"] = m
            elif row.kind == "spring_part":  # the excess over the part's capacity (≤ 0: fits)
                tag = row.name.split(" ", 2)[2].replace(" (", "_").rstrip(")")
                cols[f"spring_{row.subject}_{tag}_excess"] = m
            elif row.kind == "max_height":
                height.append(m)
        if height:
            cols["envelope_height"] = np.max(height, axis=0)
        return cols


def _degrees(sine: Any) -> Any:
    return np.degrees(np.arcsin(np.clip(sine, -1.0, 1.0)))


def _show(row: CheckRow, v: float) -> str:
    if row.kind == "transmission_deg":
        return f"{float(_degrees(v)):.1f} deg"
    return f"{v:.4g} {row.unit}"


__all__ = ["CheckRow", "GeometricChecks", "ReferencePose", "reference_pose"]
