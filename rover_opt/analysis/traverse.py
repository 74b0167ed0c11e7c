"""The ``traverse`` and ``climb`` commands: the field's metrics of one rover, written as run
folders (docs/model.md §11)."""

from __future__ import annotations

import contextlib
import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rover_opt.analysis.causes import kink_doubts
from rover_opt.analysis.climb import ClimbResult, climb_height
from rover_opt.analysis.friction import MODES, FrictionProfile, exact_model, friction_profile
from rover_opt.core.runs import RunOwner, staged_folder
from rover_opt.core.util import Progress, json_number
from rover_opt.ground.path import EnvelopePath
from rover_opt.rover.dynamics import RoverModel

log = logging.getLogger("rover_opt")


@dataclass
class TraverseRun:
    """What :func:`run_traverse` computed (and wrote, with a folder)."""

    summary: dict
    profile: FrictionProfile
    folder: Path | None


def path_summary(model: RoverModel) -> dict[str, Any]:
    """What the wheel-centre path is: ``{"kind": "offset"|"envelope", "kinks", and for an
    envelope the smoothing bound and the largest departure of the smoothed path (m) and where
    (centre abscissa, m)}``."""
    path = model.kin.path
    if not isinstance(path, EnvelopePath):
        return {"kind": "offset", "kinks": 0}
    out: dict[str, Any] = {"kind": "envelope", "kinks": len(path.kinks),
                           "smoothing_bound_m": path.smoothing}
    if not model.exact:
        out["smoothed_departure_m"] = {"max": path.departure.distance, "at_x": path.departure.x}
    return out


def traverse_summary(model: RoverModel, prof: FrictionProfile) -> dict[str, Any]:
    """The JSON of ``rover-opt traverse``: ``{"mu_required": {mode: {"max", "at", "state"}},
    ...}`` and what the path is (offset or envelope, with its smoothing)."""
    out: dict[str, Any] = {"rover": model.rover.name, "terrain": model.terrain.name,
                           "speed_m_s": prof.speed, "reference_wheel":
                           model.rover.reference_wheel, "position": model.kin.position_name,
                           "mu_required": prof.summary(),
                           "mu": model.rover.ground.mu, "states": len(prof.s),
                           "path": path_summary(model)}
    if prof.skipped:
        out["skipped_kink_states"] = [str(k) for k in prof.skipped]
        out["kink_doubts"] = [{"state": d.label, "mode": d.mode,
                               "nearest_sample": json_number(d.near),
                               "bound": json_number(d.bound),
                               "max_low_by": json_number(d.low_by)} for d in kink_doubts(prof)]
    bad = {mode: [st.as_dict() for st in prof.infeasible(mode)] for mode in MODES}
    if any(bad.values()):
        out["infeasible"] = bad
    return out


def run_traverse(model: RoverModel, speed: float = 0.0, step: float = 1e-3,
                 out: str | Path | None = None, force: bool = False,
                 progress: bool = False) -> TraverseRun:
    """μ_req along the model's route for both torque modes; with ``out``, a run folder with
    ``mu_required.csv``, ``mu_required.png`` (the profile and the rover at its worst state)
    and ``summary.json``.

    Parameters
    ----------
    speed : float
        m/s (0: quasi-static).
    step : float
        Spacing of the reference position, m.
    """
    lo, hi = model.kin.route(model.theta0)
    final = Path(out) if out is not None else None
    # Staged from the start: a folder that may not be written is refused before the work.
    stage = staged_folder(final, RunOwner("traverse", model.rover.name), force) \
        if final is not None else contextlib.nullcontext(None)
    bar = Progress(int((hi - lo) / step) + 1, "assembling", enabled=progress)
    try:
        with stage as tmp:
            prof = friction_profile(model, speed=speed, step=step, progress=bar)
            summary = traverse_summary(model, prof)
            if tmp is not None:
                table(prof, model).to_csv(tmp / "mu_required.csv", index=False)
                figure(model, prof, tmp / "mu_required.png")
                (tmp / "summary.json").write_text(json.dumps(summary, indent=2))
        return TraverseRun(summary, prof, final)
    finally:
        bar.close()


def table(prof: FrictionProfile, model: RoverModel) -> pd.DataFrame:
    """One row per state: the reference position, μ_req of both modes and the state kind."""
    d = {model.kin.position_name: prof.s, "mu_required_optimal": prof.optimal,
         "mu_required_equal": prof.equal, "state": list(prof.kind)}
    # No torques where μ_req is infinite: blank, not the LP's last iterate.
    tau = np.where(np.isfinite(prof.optimal)[:, None], prof.tau_optimal, np.nan)
    for j, w in enumerate(model.rover.wheel_names):
        d[f"tau_optimal_{w}"] = tau[:, j]
    return pd.DataFrame(d)


def figure(model: RoverModel, prof: FrictionProfile, path: Path) -> None:
    """μ_req along the route and the rover drawn at the worst state of each mode."""
    # matplotlib, and the plots that load it: only when a figure is drawn.
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rover_opt.plots.report import _x_span, draw_ground, draw_rover

    m = exact_model(model) if prof.speed == 0 else model  # the model the states came from
    th = m.theta0
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(11, 7), gridspec_kw={"height_ratios": [1, 1.3]})
    for mode, style in zip(MODES, ("C0-", "C3--"), strict=True):
        v = getattr(prof, mode)
        a0.plot(prof.s, np.where(np.isfinite(v), v, np.nan), style, lw=1.2,
                label=f"{mode} torques (max {prof.worst(mode)[0]:.3g})")
        inf = ~np.isfinite(v)
        if inf.any():
            a0.plot(prof.s[inf], np.zeros(inf.sum()), "x", color=style[:2],
                    label=f"{mode}: no torques meet the floor and motor limits")
    a0.axhline(model.rover.ground.mu, color="0.4", lw=0.8, ls=":", label="μ of the rover")
    a0.set_xlabel(f"reference position {m.kin.position_name} [m]")
    a0.set_ylabel("μ required")
    a0.grid(alpha=0.3)
    a0.legend(fontsize=8)
    lo, hi = _x_span(m, prof.states, th)
    draw_ground(a1, m.terrain, lo - 0.2, hi + 0.2)
    for mode, color in zip(MODES, ("C0", "C3"), strict=True):
        mx, at, i = prof.worst(mode)
        draw_rover(a1, m.kin, prof.states[i], th, color=color, alpha=0.9)
        a1.plot([], [], color=color, label=f"worst, {mode}: μ_req {mx:.3g} at s = {at:.3f} m")
    a1.set_aspect("equal")
    a1.legend(fontsize=8, loc="upper left")
    a1.set_xlabel("x [m]")
    a1.set_ylabel("y [m]")
    fig.suptitle(f"{model.rover.name} on {model.terrain.name}: friction needed"
                 + (f" at {prof.speed:g} m/s" if prof.speed else " (quasi-static)"))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_climb(rover: Any, mu: float | None = None, speed: float = 0.0, tol: float = 1e-3,
              upper: float | None = None, progress: bool = False) -> ClimbResult:
    """:func:`~rover_opt.analysis.climb.climb_height` with a progress line per step tried."""
    def tell(h: float, need: tuple[float, float]) -> None:
        if progress:
            log.info("step %.4f m: μ_req optimal %s, equal %s", h, _fmt(need[0]),
                     _fmt(need[1]))

    return climb_height(rover, mu=mu, speed=speed, tol=tol, upper=upper, progress=tell)


def _fmt(v: float) -> str:
    return f"{v:.4g}" if math.isfinite(v) else "inf"


__all__ = ["TraverseRun", "path_summary", "run_climb", "run_traverse", "traverse_summary"]
