"""The rover drawn on its terrain: one pose, snapshots along a route, and two designs over
each other at the same positions."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rover_opt.rover.dynamics import RoverModel  # noqa: E402
from rover_opt.rover.kinematics import Kinematics  # noqa: E402


def draw_rover(ax, kin: Kinematics, c: np.ndarray, theta: np.ndarray, color: str = "C0",
               alpha: float = 1.0, spring_color: str = "C3") -> None:
    """Links, wheels and springs of one pose (``kin``: the rover's kinematics on a terrain)."""
    R = kin.rover
    P = kin.positions(c, theta)
    r = float(theta[R.parameter_names.index(R.wheel_radius)])
    for link in R.links:
        xy = np.array([P[p] for p in link])
        ax.plot(xy[:, 0], xy[:, 1], "-", color=color, lw=2, alpha=alpha)
    for w in R.wheels:
        ax.add_patch(plt.Circle(P[w.centre], r, fill=False, color=color, lw=1.2, alpha=alpha))
        ax.plot(*P[w.centre], "o", color=color, ms=3, alpha=alpha)
    for sp in R.springs:
        a, b = P[sp.a], P[sp.b]
        s = np.linspace(0, 1, 41)
        d = b - a
        nrm = np.array([-d[1], d[0]]) / max(np.linalg.norm(d), 1e-9)
        zig = 0.012 * np.sign(np.sin(2 * np.pi * 6 * s)) * ((s > 0.15) & (s < 0.85))
        xy = a[None, :] + s[:, None] * d[None, :] + zig[:, None] * nrm[None, :]
        ax.plot(xy[:, 0], xy[:, 1], "-", color=spring_color, lw=1, alpha=alpha)


def draw_ground(ax, terrain, lo: float, hi: float) -> None:
    """The ground between ``lo`` and ``hi`` (m), shaded below: its polyline (walls vertical)
    where it is not analytic."""
    if terrain.smooth:
        xs = np.linspace(lo, hi, 800)
        yg = np.asarray(terrain.profile_function()(xs)[0]).ravel()
    else:
        xs, yg = terrain.polyline(lo, hi)
    ax.fill_between(xs, yg, yg.min() - 0.05, color="0.85")
    ax.plot(xs, yg, "k-", lw=1)


def _x_span(model: RoverModel, C: np.ndarray, theta: np.ndarray) -> tuple[float, float]:
    """Abscissas of the wheel centres over states ``C`` (every 20th), m."""
    xs = [model.kin.positions(c, theta)[w.centre][0] for c in C[:: max(len(C) // 20, 1)]
          for w in model.rover.wheels]
    xs += [model.kin.positions(C[-1], theta)[w.centre][0] for w in model.rover.wheels]
    return min(xs), max(xs)


def rover_snapshots(model: RoverModel, C: np.ndarray, theta: np.ndarray, path: Path, title: str,
                    n: int = 5, cg: np.ndarray | None = None) -> None:
    """The rover drawn on the terrain at ``n`` instants, with the CG path."""
    fig, ax = plt.subplots(figsize=(12, 4.5))
    lo, hi = _x_span(model, C, theta)
    draw_ground(ax, model.terrain, lo - 0.3, hi + 0.3)
    idx = np.linspace(0, len(C) - 1, n).round().astype(int)
    for k, i in enumerate(idx):
        draw_rover(ax, model.kin, C[i], theta, color=f"C{k % 10}", alpha=0.9)
    if cg is not None:
        ax.plot(cg[:, 0], cg[:, 1], "k--", lw=1, label="CG path")
        ax.legend(loc="upper right")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _snapshot_states(model: RoverModel, C0: np.ndarray, C1: np.ndarray, n: int
                     ) -> list[tuple[int, int]]:
    """``n`` pairs of state indices (initial, optimized) at the same reference positions,
    spread over the positions both routes cover."""
    ref = model.rover.ref_index
    s0, s1 = C0[:, ref], C1[:, ref]
    lo, hi = max(s0.min(), s1.min()), min(s0.max(), s1.max())
    if hi <= lo:  # no common stretch (not expected for one terrain): each its own spread
        return [(int(i), int(j)) for i, j in zip(np.linspace(0, len(C0) - 1, n).round(),
                                                 np.linspace(0, len(C1) - 1, n).round(),
                                                 strict=True)]
    at = np.linspace(lo, hi, n)
    return [(int(np.argmin(np.abs(s0 - a))), int(np.argmin(np.abs(s1 - a)))) for a in at]


def design_snapshots(model: RoverModel, initial: tuple, optimized: tuple, path: Path,
                     title: str, n: int = 6) -> None:
    """The initial and the optimized design drawn over each other at ``n`` reference
    positions along the route, one panel per position (no snapshot overlaps another), on the
    same scale: ``rovers.png`` of a study.

    Parameters
    ----------
    initial, optimized : (theta, C)
        Each design's parameter values and its states along the route.
    """
    fig = snapshot_figure(model, initial, optimized, title, n)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def snapshot_figure(model: RoverModel, initial: tuple, optimized: tuple, title: str,
                    n: int = 6) -> plt.Figure:
    """The figure of :func:`design_snapshots` (not saved)."""
    (th0, C0), (th1, C1) = initial, optimized
    pairs = _snapshot_states(model, C0, C1, n)
    kin, R = model.kin, model.rover
    boxes = []
    for i, j in pairs:
        pts = np.array([p for th, c in ((th0, C0[i]), (th1, C1[j]))
                        for p in kin.positions(c, th).values()])
        r = max(float(th[R.parameter_names.index(R.wheel_radius)]) for th in (th0, th1))
        boxes.append((pts[:, 0].min() - r, pts[:, 0].max() + r, pts[:, 1].min() - r,
                      pts[:, 1].max() + r))
    width = max(b[1] - b[0] for b in boxes) + 0.1
    y0 = min(b[2] for b in boxes) - 0.05
    y1 = max(b[3] for b in boxes) + 0.05
    cols = 3
    rows = -(-len(pairs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(13, 0.9 + rows * 4.2 * (y1 - y0) / width),
                             squeeze=False)
    for k, ((i, j), box) in enumerate(zip(pairs, boxes, strict=True)):
        ax = axes[k // cols, k % cols]
        mid = 0.5 * (box[0] + box[1])
        draw_ground(ax, model.terrain, mid - width / 2, mid + width / 2)
        draw_rover(ax, kin, C0[i], th0, color="0.55", alpha=0.9, spring_color="0.55")
        draw_rover(ax, kin, C1[j], th1, color="C0", spring_color="C3")
        ax.set_xlim(mid - width / 2, mid + width / 2)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_title(f"{kin.position_name} = {C1[j, R.ref_index]:.3f} m", fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(alpha=0.2)
    for k in range(len(pairs), rows * cols):
        axes[k // cols, k % cols].set_visible(False)
    axes[0, 0].plot([], [], color="0.55", lw=2, label="initial")
    axes[0, 0].plot([], [], color="C0", lw=2, label="optimized")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    fig.suptitle(f"{title}: initial (grey) and optimized (blue) at the same positions")
    fig.tight_layout()
    return fig


__all__ = ["design_snapshots", "draw_ground", "draw_rover", "rover_snapshots",
           "snapshot_figure"]
