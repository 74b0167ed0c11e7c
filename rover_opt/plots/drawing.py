"""Labelled parameter drawings of a rover, generated from its description.

Every point of a description written as ``[base, angle, [dx, dy]]`` is
``base + Λ(angle)·[dx, dy]``. The drawing shows that sum as two legs, in the frame of the
body that carries the point: first Λ(angle)·[dx, 0] along the body's x-axis, then
Λ(angle)·[0, dy] along its y-axis, each a thin arrow labelled with the expression text of
the description (``l2``, ``-l1``, …); the legs and the pose are
:mod:`rover_opt.plots.dimensions`, this module lays out and draws the figure. Nothing is
special-cased: any description that :func:`rover_opt.rover.rover_file.load_rover` accepts can
be drawn (see docs/model.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from rover_opt.plots.dimensions import Leg, dimension_legs, rest_pose, rotation  # noqa: E402
from rover_opt.plots.report import draw_rover  # noqa: E402
from rover_opt.rover.description import RoverDescription  # noqa: E402

# Colours of the body frames the legs are drawn in (C3 is the spring's, grey the rover's).
FRAME_COLOURS = ("C0", "C2", "C1", "C4", "C9", "C6", "C5", "C8", "C7")
GREEK = {"alpha", "beta", "gamma", "delta", "epsilon", "zeta", "eta", "theta", "iota", "kappa",
         "lambda", "mu", "nu", "xi", "pi", "rho", "sigma", "tau", "upsilon", "phi", "chi", "psi",
         "omega"}
FONT = 7          # pt, leg labels
NAME_FONT = 8     # pt, point names
STAGGER = 0.028   # m between parallel dimension lines that would overlap


def _radius(rover: RoverDescription) -> float:
    return float(rover.parameters[rover.wheel_radius])


def _wheel(rover: RoverDescription, name: str):
    return next(w for w in rover.wheels if w.name == name)


def _tex(name: str) -> str:
    """``theta_b`` → ``$\\theta_{b}$`` for Greek angle names; other names unchanged."""
    head, _, tail = name.partition("_")
    if head.lower() not in GREEK:
        return name
    sym = "\\" + head
    return f"${sym}_{{{tail}}}$" if tail else f"${sym}$"


class _Placer:
    """Puts each text at the first candidate position whose box overlaps nothing placed:
    other texts (weight 10) and the markers and lines drawn (weight 1, sampled as small
    boxes). All boxes are in display pixels."""

    TEXT, LINE = 10.0, 1.0

    def __init__(self, ax):
        self.ax = ax
        self.renderer = ax.figure.canvas.get_renderer()
        self.boxes = np.zeros((0, 5))  # x0, y0, x1, y1, weight

    def _add(self, rows) -> None:
        self.boxes = np.vstack([self.boxes, np.atleast_2d(rows)])

    def block(self, xy, size: float = 4.0) -> None:
        """Keep labels off a marker at ``xy`` (data units; a square of ±``size`` px)."""
        x, y = self.ax.transData.transform(xy)
        self._add([x - size, y - size, x + size, y + size, self.TEXT])

    def block_line(self, xy: np.ndarray, half: float = 1.5) -> None:
        """Keep labels off a polyline ``xy`` (n, 2) in data units."""
        d = self.ax.transData.transform(np.asarray(xy, dtype=float))
        rows = []
        for p, q in zip(d[:-1], d[1:], strict=True):
            n = max(2, int(np.linalg.norm(q - p) / 4) + 1)
            for t in np.linspace(0, 1, n):
                x, y = p + t * (q - p)
                rows.append([x - half, y - half, x + half, y + half, self.LINE])
        if rows:
            self._add(rows)

    def _cost(self, bb, ignore: tuple | None) -> float:
        B = self.boxes
        hit = ~((bb.x1 + 1 < B[:, 0]) | (B[:, 2] + 1 < bb.x0) | (bb.y1 + 1 < B[:, 1])
                | (B[:, 3] + 1 < bb.y0))
        if ignore is not None:  # line samples on the label's own segment (display px)
            p, q = ignore
            cx, cy = 0.5 * (B[:, 0] + B[:, 2]), 0.5 * (B[:, 1] + B[:, 3])
            d = q - p
            t = np.clip(((cx - p[0]) * d[0] + (cy - p[1]) * d[1]) / max(d @ d, 1e-12), 0, 1)
            dist = np.hypot(cx - p[0] - t * d[0], cy - p[1] - t * d[1])
            hit &= ~((B[:, 4] == self.LINE) & (dist < 3.0))
        return float(B[hit, 4].sum())

    def place(self, text: str, candidates: list[tuple[np.ndarray, tuple[float, float]]],
              segment: tuple[np.ndarray, np.ndarray] | None = None, **kw):
        """``candidates``: (anchor in data units, offset in points); the first whose box
        overlaps nothing placed wins, else the least overlapping. Alignment follows the
        offset's sign, so text grows away from its anchor. Lines lying on ``segment`` (data
        units: the label's own line, and links drawn along it) do not count."""
        seg = None if segment is None else tuple(self.ax.transData.transform(np.asarray(segment)))
        best, best_cost, best_bb = None, math.inf, None
        for xy, (dx, dy) in candidates:
            ha = "left" if dx > 0.5 else "right" if dx < -0.5 else "center"
            va = "bottom" if dy > 0.5 else "top" if dy < -0.5 else "center"
            t = self.ax.annotate(text, xy, xytext=(dx, dy), textcoords="offset points",
                                 ha=ha, va=va, **kw)
            bb = t.get_window_extent(self.renderer)
            cost = self._cost(bb, seg)
            if cost < best_cost:
                if best is not None:
                    best.remove()
                best, best_cost, best_bb = t, cost, bb
                if cost == 0:
                    break
            else:
                t.remove()
        self._add([best_bb.x0, best_bb.y0, best_bb.x1, best_bb.y1, self.TEXT])
        return best


def _ring(r: float) -> list[tuple[float, float]]:
    d = r / math.sqrt(2)
    return [(d, d), (-d, d), (d, -d), (-d, -d), (0, r), (0, -r), (r, 0), (-r, 0)]


def _side(lg: Leg) -> np.ndarray:
    """Unit vector along the leg frame's −y (x-leg) or −x (y-leg), whatever the leg's sign."""
    d = (lg.end - lg.start) / lg.length
    side = np.array([d[1], -d[0]]) if lg.value > 0 else np.array([-d[1], d[0]])
    return -side if lg.axis == "y" else side


def _stagger(legs: list[Leg], min_sep: float) -> list[float]:
    """Perpendicular shift (m, toward the leg frame's −y for x-legs, −x for y-legs) for each
    leg so that no two parallel dimension lines lie on top of each other."""
    shifts = [0.0] * len(legs)
    placed: list[tuple[np.ndarray, np.ndarray]] = []   # (start, end) of drawn lines
    order = sorted(range(len(legs)), key=lambda i: legs[i].length)
    for i in order:
        lg = legs[i]
        if lg.length == 0:
            continue
        d = (lg.end - lg.start) / lg.length
        side = _side(lg)
        for k in range(12):
            s, e = lg.start + k * STAGGER * side, lg.end + k * STAGGER * side
            clash = False
            for ps, pe in placed:
                q = pe - ps
                ql = np.linalg.norm(q)
                if ql == 0 or abs(d[0] * q[1] - d[1] * q[0]) / ql > 1e-6:
                    continue  # not parallel
                off = s - ps
                if abs(off[0] * d[1] - off[1] * d[0]) > min_sep:
                    continue  # parallel but apart
                a0, a1 = sorted((0.0, float(np.dot(e - s, d))))
                b0, b1 = sorted((float(np.dot(ps - s, d)), float(np.dot(pe - s, d))))
                if min(a1, b1) - max(a0, b0) > 1e-9:
                    clash = True
                    break
            if not clash:
                shifts[i] = k * STAGGER
                placed.append((s, e))
                break
    return shifts


def parameter_figure(rover: RoverDescription, path: str | Path, title: str | None = None
                     ) -> None:
    """Draw the rover at rest on flat ground with every geometric parameter labelled.

    The pose is :func:`rest_pose` (rearmost wheel touching at x = 0, m). Drawn: links,
    wheels and springs (:func:`rover_opt.plots.report.draw_rover`); both legs of every offset
    point (:func:`dimension_legs`) as thin arrows coloured by the body frame they are written
    in and labelled with their expression text (zero-length parameter legs as
    ``"-l15 = 0"`` at their point; overlapping parallel legs are drawn side by side, with
    dotted extension lines); the name of every point (coinciding points, such as the two
    ends of a closure loop, share a label); the root wheel's carrier frame (origin and axes);
    centres of mass (not those a structure generates per member); wheel names with the
    number of physical wheels each stands for; springs.

    Parameters
    ----------
    rover : RoverDescription
        Any description; its parameter values give the pose.
    path : str or Path
        Output image file (PNG at 110 dpi; the suffix selects the format).
    title : str, optional
        Figure title; default ``"<name>: geometric parameters at rest on flat ground"``.

    Raises
    ------
    AssemblyError
        If the rover cannot be assembled at rest on flat ground.
    """
    kin, c, theta = rest_pose(rover)
    # The centres of mass a structure generates (one per member) are no geometric parameters,
    # and their expressions would bury the drawing: not drawn.
    hidden = set(rover.structure.points) if rover.structure is not None else set()
    P = {n: xy for n, xy in kin.positions(c, theta).items() if n not in hidden}
    legs = [lg for lg in dimension_legs(rover, kin, c, theta) if lg.point not in hidden]
    r = _radius(rover)
    frames = list(rover.angles)
    colour = {a: FRAME_COLOURS[i % len(FRAME_COLOURS)] for i, a in enumerate(frames)}
    colour[None] = "k"

    # Extent: points, wheels and the (staggered) dimension lines, with room for labels.
    shifts = _stagger(legs, 0.6 * STAGGER)
    ends = [lg.start + sh * _side(lg) for lg, sh in zip(legs, shifts, strict=True)
            if lg.length > 0]
    ends += [lg.end + sh * _side(lg) for lg, sh in zip(legs, shifts, strict=True)
             if lg.length > 0]
    pts = np.array(list(P.values()) + ends)
    cen = np.array([P[w.centre] for w in rover.wheels])
    lo = np.minimum(pts.min(axis=0), cen.min(axis=0) - r)
    lo = np.minimum(lo, [np.inf, 0.0]) - np.array([0.06, 0.03])
    hi = np.maximum(pts.max(axis=0), cen.max(axis=0) + r) + np.array([0.08, 0.06])
    width = 11.0
    span = hi - lo
    height = max(3.5, 0.91 * width * span[1] / span[0] + 2.0)
    fig, ax = plt.subplots(figsize=(width, height))
    fig.subplots_adjust(left=0.07, right=0.98, top=1 - 0.4 / height, bottom=1.35 / height)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.apply_aspect()

    # Ground, rover.
    ax.axhline(0.0, color="k", lw=1)
    ax.fill_between([lo[0], hi[0]], [0, 0], [lo[1], lo[1]], color="0.92", zorder=0)
    draw_rover(ax, kin, c, theta, color="0.55")
    placer = _Placer(ax)
    placer.block_line(np.array([[lo[0], 0.0], [hi[0], 0.0]]))
    for link in rover.links:
        placer.block_line(np.array([P[p] for p in link]))
    ring = np.linspace(0, 2 * np.pi, 73)
    for w in rover.wheels:
        placer.block_line(P[w.centre] + r * np.c_[np.cos(ring), np.sin(ring)])
    for sp in rover.springs:
        placer.block_line(np.array([P[sp.a], P[sp.b]]), half=5.0)

    # Root frame: origin and axes of the root wheel's carrier.
    root = _wheel(rover, rover.root)
    O = P[root.centre]
    a_root = float(c[len(rover.wheels) + frames.index(root.carrier)])
    axes = [(rotation(a_root) @ np.array([1.0, 0.0]), "x"),
            (rotation(a_root) @ np.array([0.0, 1.0]), "y")]
    ax_len = 0.6 * r
    for e, _ in axes:
        ax.annotate("", O + ax_len * e, O, arrowprops=dict(arrowstyle="-|>", lw=1.6, color="k",
                                                           shrinkA=0, shrinkB=0,
                                                           mutation_scale=10), zorder=6)
        placer.block_line(np.array([O, O + ax_len * e]), half=2.5)
    ax.plot(*O, "ks", ms=5, zorder=7)

    # Legs: arrows (staggered where parallel ones would overlap), with extension lines.
    lines = []
    for lg, sh in zip(legs, shifts, strict=True):
        if lg.length == 0:
            continue
        col = colour[lg.frame]
        side = _side(lg)
        s, e = lg.start + sh * side, lg.end + sh * side
        if sh > 0:  # extension lines from the true ends to the shifted dimension line
            for p, q in ((lg.start, s), (lg.end, e)):
                ext = np.array([p, q + 0.006 * side])
                ax.plot(*ext.T, ":", color=col, lw=0.7, zorder=4)
                placer.block_line(ext, half=1.0)
        ax.annotate("", e, s, arrowprops=dict(arrowstyle="-|>", lw=0.8, color=col, shrinkA=0,
                                              shrinkB=0, mutation_scale=8), zorder=5)
        placer.block_line(np.array([s, e]))
        lines.append((lg, s, e, col))

    # Points: markers, then names (coinciding points, e.g. a closed loop, share one label).
    groups: list[list[str]] = []
    for n in P:
        for g in groups:
            if np.linalg.norm(P[g[0]] - P[n]) < 1e-9:
                g.append(n)
                break
        else:
            groups.append([n])
    coms = {b.com: b.name for b in rover.bodies}
    for g in groups:
        xy = P[g[0]]
        if any(n in coms for n in g):
            ax.plot(*xy, "o", ms=8, mfc="white", mec="k", mew=1.0, zorder=8)
            ax.plot(*xy, "+", ms=8, color="k", mew=1.0, zorder=9)
        else:
            ax.plot(*xy, "o", ms=3.5, color="k", zorder=8)
        placer.block(xy, 5.0)
    box = dict(fc="white", ec="none", alpha=0.75, pad=0.3)
    for e, lab in axes:
        tip = O + ax_len * e
        sub = _tex(root.carrier).strip("$")
        placer.place(f"{lab}$_{{{sub}}}$", [(tip, o) for o in _ring(5)], fontsize=NAME_FONT,
                     zorder=10)
    for g in groups:
        names = [f"{n} (CoM {coms[n]})" if n in coms else n for n in g]
        xy = P[g[0]]
        placer.place(" = ".join(names), [(xy, o) for o in _ring(6) + _ring(13)],
                     fontsize=NAME_FONT, fontweight="bold", zorder=10, bbox=box)

    # Zero-length parameter legs, at their point.
    zero_at: dict[str, list[Leg]] = {}
    for lg in legs:
        if lg.length == 0:
            zero_at.setdefault(lg.point, []).append(lg)
    for name, zl in zero_at.items():
        xy = P[name]
        placer.place(", ".join(f"{lg.label} = 0" for lg in zl),
                     [(xy, o) for o in _ring(8) + _ring(16)],
                     fontsize=FONT, color=colour[zl[0].frame], zorder=10, bbox=box)

    # Springs.
    for sp in rover.springs:
        mid = 0.5 * (P[sp.a] + P[sp.b])
        placer.place(f"spring {sp.name}: stiffness {sp.stiffness}, free length {sp.free_length}",
                     [(mid, o) for o in ((9, 0), (-9, 0), (9, 9), (-9, 9), (9, -9), (-9, -9))],
                     fontsize=FONT, color="C3", zorder=10, bbox=box)

    # Leg labels: in a gap of their own line, as on an engineering drawing; a line too short
    # for its label has it beside, preferably on its outer side (away from the legs it was
    # moved off) if it was shifted, else on the other side.
    sh_drawn = [x for lg, x in zip(legs, shifts, strict=True) if lg.length > 0]
    for (lg, s, e, col), sh in zip(lines, sh_drawn, strict=True):
        px = np.linalg.norm(ax.transData.transform(e) - ax.transData.transform(s))
        along = (0.5, 0.35, 0.65, 0.2, 0.8)
        cands = [(s + f * (e - s), (0.0, 0.0)) for f in along] if px > 7 * len(lg.label) + 20 \
            else []
        out = _side(lg) if sh > 0 else -_side(lg)
        cands += [(s + f * (e - s), tuple(float(v) for v in sgn * 4 * out))
                  for sgn in (1, -1) for f in along]
        placer.place(lg.label, cands, segment=(s, e), fontsize=FONT, color=col, zorder=10,
                     bbox=dict(fc="white", ec="none", alpha=1.0, pad=0.25))

    # Wheels: name and the physical wheels it stands for, low inside the circle.
    for w in rover.wheels:
        spots = [P[w.centre] + r * np.array(v) for v in ((0, -0.6), (-0.45, -0.45),
                                                           (0.45, -0.45), (-0.55, 0.3),
                                                           (0.55, 0.3), (0, 0.6))]
        placer.place(f"{w.name} (×{w.count})", [(xy, (0, 0)) for xy in spots],
                     fontsize=FONT, color="0.3", style="italic", zorder=10)

    # Legend and notes.
    handles = [Line2D([], [], color=colour[a], lw=1.2, label=f"offset in the {_tex(a)} frame")
               for a in frames if any(lg.frame == a for lg in legs)]
    if any(lg.frame is None for lg in legs):
        handles.append(Line2D([], [], color="k", lw=1.2, label="offset in world axes"))
    handles.append(Line2D([], [], color="0.55", lw=2, label="links, wheels"))
    if rover.springs:
        handles.append(Line2D([], [], color="C3", lw=1, label="spring"))
    if rover.bodies:
        handles.append(Line2D([], [], marker="o", ls="", ms=8, mfc="white", mec="k",
                              label="centre of mass"))
    handles.append(Line2D([], [], marker="s", ls="", ms=5, color="k",
                          label=f"root frame ({root.centre}, {_tex(root.carrier)})"))
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=FONT + 1, frameon=False,
               bbox_to_anchor=(0.5, 0.32 / height))
    notes = ["Each point [base, angle, [dx, dy]] = base + Λ(angle)·[dx, 0] + Λ(angle)·[0, dy], "
             "drawn as two legs in the frame of the carrying body."]
    mids = [f"{n} = midpoint of {d.mid[0]} and {d.mid[1]}" for n, d in rover.points.items()
            if d.mid]
    loops = [f"loop {n}: {a} ≡ {b}" for n, (a, b) in rover.loops.items()]
    if mids or loops:
        notes.append("; ".join(mids + loops) + ".")
    fig.text(0.5, 0.06 / height, "\n".join(notes), ha="center", va="bottom", fontsize=FONT)
    ax.set_xlabel("x [m]", fontsize=FONT + 1)
    ax.set_ylabel("y [m]", fontsize=FONT + 1)
    ax.tick_params(labelsize=FONT)
    ax.grid(alpha=0.2, lw=0.5)
    ax.set_title(title if title is not None
                 else f"{rover.name}: geometric parameters at rest on flat ground",
                 fontsize=NAME_FONT + 2)
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["parameter_figure"]
