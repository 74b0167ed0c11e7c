"""A rover's crossing on soft soil (docs/model.md §18.2): along the route, each wheel's slip,
sinkage, drawbar-pull margin and motor torque, and the drive's energy with the soil's losses,
for the optimal controller on soil and for equal torques.

The states are the rigid model's (the linkage rides on the ground's surface: the sinkage of a
few centimetres is reported, not fed back into the geometry); the loads and pulls they need
come from eq. 54 and the ground-force maps, and the soil decides what each costs
(:mod:`rover_opt.rover.soil_traction`).
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rover_opt.core.runs import RunOwner, staged_folder
from rover_opt.core.util import Progress, raise_if_interrupted
from rover_opt.ground.soil import Soil
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.soil_traction import (
    MODES,
    SoilTraction,
    SoilTractionResult,
    SoilWheel,
    soil_wheel,
)
from rover_opt.rover.traction import TractionController


@dataclass
class SoilProfile:
    """One crossing on soil: per state (first axis) and wheel (second), for each controller
    in :data:`MODES` (``by_mode[mode][field]``: success, slip, sinkage_m, margin, torque_Nm,
    N, f, power_W), the reference positions ``s`` (m), the soil names under the wheels, and
    the rigid ground's least-loss crossing for comparison (``rigid_power_W``)."""

    s: np.ndarray
    speed: float
    by_mode: dict[str, dict[str, np.ndarray]]
    soil_names: list[tuple[str, ...]]
    rigid_power_W: np.ndarray
    dt: np.ndarray  # the time weight of each state, s (trapezoid over dσ/u)
    max_slip: float
    wheel_names: tuple[str, ...] = ()
    rigid_feasible: bool = True
    reasons: dict[str, list[str]] = field(default_factory=dict)  # per mode, per stuck stretch

    def energy(self, mode: str) -> float:
        """∫ the drive's power dt, J (inf where a state has no forces)."""
        d = self.by_mode[mode]
        return float(np.dot(self.dt, d["power_W"])) if d["success"].all() else math.inf

    def summary(self) -> dict[str, Any]:
        """The JSON of ``traverse --soil``: per controller the largest sinkage and slip, the
        least drawbar-pull margin (each with where), the energy, and the stretches without
        forces; the rigid ground's energy beside it."""
        # The distance the reference wheel centre travels (Σ dt·u): designs of different
        # lengths cross routes of different lengths, and on sand the energy grows with it.
        dist = float(np.sum(self.dt) * self.speed)
        out: dict[str, Any] = {"speed_m_s": self.speed, "max_slip_allowed": self.max_slip,
                               "distance_m": dist,
                               "grounds": sorted({n for t in self.soil_names for n in t}),
                               "rigid_energy_J": float(np.dot(self.dt, self.rigid_power_W))
                               if self.rigid_feasible else None}
        for mode in MODES:
            d = self.by_mode[mode]
            ok = d["success"]
            z, sl, mg = d["sinkage_m"], np.abs(d["slip"]), d["margin"]

            out[mode] = {"feasible": bool(ok.all()), "energy_J": self.energy(mode),
                         "energy_J_per_m": self.energy(mode) / dist if dist else math.nan,
                         "max_sinkage_m": _worst_of(self.s, z, ok, True, self.wheel_names),
                         "max_slip": _worst_of(self.s, sl, ok, True, self.wheel_names),
                         "min_drawbar_margin": _worst_of(self.s, mg, ok, False,
                                                         self.wheel_names),
                         "infeasible_stretches": stretches(self.s, ~ok),
                         "stuck_because": list(self.reasons.get(mode, []))}
        return finite_or_null(out)


def _worst_of(s: np.ndarray, a: np.ndarray, ok: np.ndarray, largest: bool,
              names: tuple[str, ...] = ()) -> dict[str, Any]:
    """The largest (or least) entry of ``a`` over the states where ``ok``, with where and
    which wheel (its index)."""
    flat = np.where(ok[:, None], a, np.nan)
    if not np.isfinite(flat).any():
        return {"value": math.nan, "at": math.nan, "wheel": None}
    i = np.nanargmax(flat) if largest else np.nanargmin(flat)
    k, j = np.unravel_index(i, a.shape)
    return {"value": float(a[k, j]), "at": float(s[k]), "wheel": names[j] if names else int(j)}


def finite_or_null(obj: Any) -> Any:
    """The same structure with every NaN or infinity as None: JSON without them (strict
    parsers refuse ``NaN`` and ``Infinity``)."""
    if isinstance(obj, dict):
        return {k: finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_null(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def stretches(s: np.ndarray, bad: np.ndarray) -> list[list[float]]:
    """Ranges [from, to] (m) of consecutive states where ``bad`` holds."""
    out, start = [], None
    for i, b in enumerate(bad):
        if b and start is None:
            start = i
        if start is not None and (not b or i == len(bad) - 1):
            end = i if b else i - 1
            out.append([float(s[start]), float(s[end])])
            start = None
    return out


def soil_profile(model: RoverModel, wheel: SoilWheel, soil_at: Callable[[float], Soil | None],
                 speed: float, step: float = 0.01, max_slip: float | None = None,
                 theta: np.ndarray | None = None, progress: Any = None,
                 states: tuple[np.ndarray, np.ndarray] | None = None,
                 modes: tuple[str, ...] = MODES, N_min: float | None = None,
                 control: dict[str, Any] | None = None) -> SoilProfile:
    """The controllers on soil at every state of the model's route.

    Parameters
    ----------
    model : RoverModel
    wheel : SoilWheel
    soil_at : callable
        The soil at a ground abscissa x (m), None where the ground is rigid: each wheel's is
        looked up at its contact.
    speed : float
        Constant speed u, m/s (> 0: a wheel that does not turn has no slip).
    step : float
        Spacing of the reference position, m.
    max_slip : float, optional
        Largest |slip| (default :data:`~rover_opt.rover.soil_traction.DEFAULT_MAX_SLIP`).
    progress : optional
        A :class:`~rover_opt.core.util.Progress` (called with the states done).
    states : (xs, C), optional
        The states already assembled (reference positions, m, and coordinates (n, nc)) instead
        of the route at ``step``.
    modes : tuple of str
        The controllers to run (default both); the others' entries stay NaN and unsuccessful.
    N_min : float, optional
        Least normal force of a planar wheel, N (default: the description's).
    control : dict, optional
        What the optimal controller chooses its forces for, and its bounds (``aim``,
        ``sinkage_cap``, ``margin_floor`` of :class:`~rover_opt.rover.soil_traction.SoilTraction`;
        default the least power).
    """
    if not speed > 0:
        raise ValueError(f"a crossing on soil needs a speed > 0 m/s, got {speed!r}")
    th = model.theta0 if theta is None else np.asarray(theta, dtype=float)
    st = SoilTraction(model, wheel, max_slip=max_slip, N_min=N_min, **(control or {}))
    if states is None:
        lo, hi = model.kin.route(th)
        n = max(int(math.ceil((hi - lo) / step)), 1) + 1
        xs = np.linspace(lo, hi, n)
        C = model.kin.march(xs, th)
    else:
        xs, C = (np.asarray(a, dtype=float) for a in states)
        n = len(xs)
    T = model.evaluate_route(C, th)
    rigid = TractionController(model)
    nw = model.nw
    fields = ("slip", "sinkage_m", "margin", "torque_Nm", "N", "f")
    by_mode = {m: {**{k: np.full((n, nw), np.nan) for k in fields},
                   "success": np.zeros(n, bool), "power_W": np.full(n, np.nan),
                   "loss_W": np.full(n, np.nan)} for m in MODES}
    names, rigid_p, rigid_ok, rigid_forces = [], np.empty(n), np.ones(n, bool), []
    prev: dict[str, np.ndarray | None] = {m: None for m in MODES}
    for i in range(n):
        raise_if_interrupted()
        t = T.at(i)
        soils = tuple(soil_at(float(C[i, j])) for j in range(nw))
        names.append(tuple("rigid" if sl is None else (sl.name or "soil") for sl in soils))
        q = rigid.solve(t, speed)
        rel = np.asarray(t.E) * speed
        rigid_p[i] = q.power + float(np.dot(q.tau, rel))
        rigid_ok[i] = q.feasible
        rigid_forces.append((q.N, q.f))
        work = speed * t.required_drive(speed, 0.0)  # u·τ·E by eq. 54, W
        for mode in modes:
            r = st.solve(t, speed, 0.0, soils, mode, prev[mode])
            if not r.success and prev[mode] is not None:
                r = st.solve(t, speed, 0.0, soils, mode)  # from the plain start
            _store(by_mode[mode], i, r)
            by_mode[mode]["loss_W"][i] = r.power - work
            prev[mode] = r.x if r.success else None
        if progress is not None:
            progress(i + 1)
    # dt = dσ/u with dσ = dx/g_s, trapezoid weights.
    w = np.zeros(n)
    dsig = np.diff(xs) / (0.5 * (T.g_s[1:] + T.g_s[:-1]))
    w[:-1] += dsig / 2
    w[1:] += dsig / 2
    # Why each stuck stretch is stuck, judged at its first state.
    reasons: dict[str, list[str]] = {}
    for mode in modes:
        bad = ~by_mode[mode]["success"]
        starts = [i for i in range(n) if bad[i] and (i == 0 or not bad[i - 1])]
        reasons[mode] = [st.diagnose(T.at(i), speed, tuple(
            soil_at(float(C[i, j])) for j in range(nw)), *rigid_forces[i]) for i in starts]
    return SoilProfile(xs, float(speed), by_mode, names, rigid_p, w / speed, st.max_slip,
                       tuple(model.rover.wheel_names), bool(rigid_ok.all()), reasons)


def _store(d: dict[str, np.ndarray], i: int, r: SoilTractionResult) -> None:
    d["success"][i] = r.success
    d["power_W"][i] = r.power
    for k, v in (("slip", r.slip), ("sinkage_m", r.sinkage), ("margin", r.margin),
                 ("torque_Nm", r.torque), ("N", r.N), ("f", r.f)):
        d[k][i] = v


@dataclass
class SoilRun:
    """What :func:`run_soil_traverse` computed (and wrote, with a folder)."""

    summary: dict
    profile: SoilProfile
    folder: Path | None


def run_soil_traverse(model: RoverModel, soil: Soil | None = None, speed: float | None = None,
                      step: float = 0.01, out: str | Path | None = None, force: bool = False,
                      progress: bool = False) -> SoilRun:
    """``rover-opt traverse --soil``: :func:`soil_profile` over the model's route, on ``soil``
    everywhere (default: the terrain's own soil and patches), at ``speed`` (default: the
    description's drive speed); with ``out``, a run folder with ``soil.csv`` (a row per
    state and controller, columns per wheel), ``soil.png`` and ``summary.json``.

    Raises
    ------
    ConfigError
        The rover has no ``wheel.width``.
    ValueError
        Neither ``soil`` nor a soft terrain.
    """
    terrain = model.terrain
    if soil is None and not terrain.soft:
        raise ValueError(f"the terrain {terrain.name!r} is rigid everywhere: give a soil "
                         "(--soil) or a terrain with soil: or soil_patches:")
    wheel = soil_wheel(model)
    u = model.rover.drive.speed if speed is None or speed <= 0 else float(speed)
    lookup = (lambda x: soil) if soil is not None else terrain.soil_at
    lo, hi = model.kin.route(model.theta0)
    final = Path(out) if out is not None else None
    stage = staged_folder(final, RunOwner("traverse", model.rover.name), force) \
        if final is not None else contextlib.nullcontext(None)
    bar = Progress(max(int(math.ceil((hi - lo) / step)), 1) + 1, "on soil", enabled=progress)
    try:
        with stage as tmp:
            prof = soil_profile(model, wheel, lookup, u, step=step, progress=bar)
            summary = {"rover": model.rover.name, "terrain": terrain.name,
                       "position": model.kin.position_name,
                       "wheel": {"radius_m": wheel.radius, "width_m": wheel.width,
                                 "grouser_height_m": wheel.grouser_height},
                       "states": len(prof.s), **prof.summary()}
            if tmp is not None:
                soil_table(prof, model).to_csv(tmp / "soil.csv", index=False)
                soil_figure(model, prof, tmp / "soil.png")
                (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
        return SoilRun(summary, prof, final)
    finally:
        bar.close()


def soil_table(prof: SoilProfile, model: RoverModel) -> pd.DataFrame:
    """One row per state and controller: the position, the controller, whether it found
    forces, the power, and per wheel its ground, load, pull, slip, sinkage, margin and motor
    torque."""
    rows = []
    for mode in MODES:
        d = prof.by_mode[mode]
        for i, x in enumerate(prof.s):
            r: dict[str, Any] = {model.kin.position_name: x, "controller": mode,
                                 "feasible": bool(d["success"][i]), "power_W": d["power_W"][i]}
            for j, w in enumerate(prof.wheel_names):
                r[f"ground_{w}"] = prof.soil_names[i][j]
                for k, col in (("N", "N_N"), ("f", "f_N"), ("slip", "slip"),
                               ("sinkage_m", "sinkage_m"), ("margin", "margin"),
                               ("torque_Nm", "torque_Nm")):
                    r[f"{col}_{w}"] = d[k][i, j]
            rows.append(r)
    return pd.DataFrame(rows)


def soil_figure(model: RoverModel, prof: SoilProfile, path: Path) -> None:
    """Slip, sinkage and drawbar-pull margin of every wheel along the route (optimal
    controller solid, equal torques dashed), the states without forces marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    for k, (key, label, scale) in enumerate((("slip", "slip", 1.0),
                                             ("sinkage_m", "sinkage [mm]", 1e3),
                                             ("margin", "drawbar-pull margin", 1.0))):
        ax = axes[k]
        for mode, ls in zip(MODES, ("-", "--"), strict=True):
            d = prof.by_mode[mode]
            for j, w in enumerate(prof.wheel_names):
                y = np.where(d["success"], d[key][:, j] * scale, np.nan)
                ax.plot(prof.s, y, ls, color=f"C{j}", lw=1.1,
                        label=f"{w} ({mode})" if k == 0 else None)
            bad = ~d["success"]
            if bad.any():
                ax.plot(prof.s[bad], np.zeros(bad.sum()), "x", color="0.3" if mode == "optimal"
                        else "0.6", ms=4, label=f"no forces ({mode})" if k == 0 else None)
        if key == "slip":
            for v in (prof.max_slip, -prof.max_slip):
                ax.axhline(v, color="0.5", lw=0.8, ls=":")
        if key == "margin":
            ax.axhline(0.0, color="0.5", lw=0.8, ls=":")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=4)
    axes[-1].set_xlabel(f"reference position {model.kin.position_name} [m]")
    fig.suptitle(f"{model.rover.name} on {model.terrain.name}, soft soil at {prof.speed:g} m/s "
                 f"(solid: optimal forces, dashed: equal torques)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["SoilProfile", "SoilRun", "finite_or_null", "run_soil_traverse", "soil_figure",
           "soil_profile", "soil_table", "stretches"]
