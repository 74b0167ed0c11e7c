"""Figures of ``rover-opt stability``: the flat pose's tip-over angle in every direction, and
the angles along a route with the rover drawn where the least is."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rover_opt.plots.report import draw_ground, draw_rover  # noqa: E402
from rover_opt.rover.dynamics import RoverModel  # noqa: E402


def polar_figure(rep: Any, path: Path) -> None:
    """The steepest plane the rover stands on, per direction of its fall line (0°: falling
    ahead, 90°: the right side lower), on flat ground at rest."""
    psi = np.radians(np.append(rep.polar_deg[:, 0], rep.polar_deg[0, 0]))
    ang = np.append(rep.polar_deg[:, 1], rep.polar_deg[0, 1])
    fig = plt.figure(figsize=(5.5, 5.5))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)  # clockwise: the right side at 90°
    ax.plot(psi, ang, "C0-", lw=2)
    ax.fill(psi, ang, color="C0", alpha=0.15)
    ax.set_rlim(0, 90)
    ax.set_title(f"{rep.rover}: tip-over angle (deg) by fall-line direction, the suspension "
                 f"locked\ntrack {rep.track_m:.3g} m, CG {rep.cg_height_m:.3g} m high; least "
                 f"{rep.flat['least_deg']:.1f}°; side slope free "
                 f"{rep.flat['side_slope_deg']:.1f}°", fontsize=9)
    ax.set_xticks(np.radians([0, 90, 180, 270]))
    ax.set_xticklabels(["downhill\n(ahead lower)", "right lower", "uphill", "left lower"],
                       fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def route_figure(rep: Any, model: RoverModel, path: Path) -> None:
    """The tip-over angles along the route (side slope with the suspension free and locked,
    uphill, downhill, least) above the ground with the rover drawn where the side slope is
    least."""
    df, x = rep.route, rep.route[rep.position].to_numpy()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5), height_ratios=[1.2, 1])
    for k, style, label in (("side_slope_deg", "C0-", "side slope (suspension free)"),
                            ("side_slope_locked_deg", "C0:", "side slope (locked)"),
                            ("uphill_deg", "C1-", "uphill (locked)"),
                            ("downhill_deg", "C2-", "downhill (locked)"),
                            ("least_deg", "k--", "least (locked)")):
        a1.plot(x, df[k], style, label=label)
    a1.set_ylabel("tip-over angle, deg")
    a1.set_xlabel(f"{rep.position} (m)")
    a1.legend(fontsize=7, ncol=3)
    a1.grid(alpha=0.3)
    i = int(df["side_slope_deg"].idxmin())
    a1.axvline(x[i], color="0.5", lw=0.8)
    c = rep.states[i]
    P = model.kin.positions(c, model.theta0)
    xs_w = [P[w.centre][0] for w in model.rover.wheels]
    r = float(model.param(model.rover.wheel_radius))
    draw_ground(a2, model.terrain, min(xs_w) - 3 * r, max(xs_w) + 3 * r)
    draw_rover(a2, model.kin, c, model.theta0)
    a2.set_aspect("equal")
    a2.set_title(f"the least side slope, {df['side_slope_deg'].iloc[i]:.1f}° (suspension "
                 f"free), at {rep.position} = {x[i]:.3f} m", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
