"""Drive the exported MuJoCo model over the route and measure how far the planar model holds
(docs/model.md §13).

The planar inverse run gives, along the reference wheel's arc length σ, the torques (traction
QP or equal), the normal forces and the pose. MuJoCo then starts from the planar start pose,
settles at rest with the wheels braked (the static comparison), is given the planar velocities
and drives with the planar torques fed forward (looked up at the σ where MuJoCo's reference
wheel is on the planar path, :mod:`~rover_opt.export.mujoco_drive`) plus a PI loop with
anti-windup on the reference wheel's speed. Each wheel touches its own contact plane, tangent
to the planar model's ground under it (:class:`~rover_opt.export.mujoco_rig.Rig`). Recorded
per physical wheel: the normal force against the planar one (split between the two wheels of
a pair), the slip speed of the contact point; and the body pitch, the speed and the closure
error of every loop.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from rover_opt.analysis.simulate import Route, inverse_dynamics
from rover_opt.core.runs import RunOwner, staged_folder
from rover_opt.core.util import Progress
from rover_opt.export.mjcf import MujocoExport, export_mujoco
from rover_opt.export.mujoco_drive import (
    CONTACT_WINDOW,
    Plan,
    SpeedLoop,
    first_contacts,
    outside_windows,
)
from rover_opt.export.mujoco_rig import Rig, import_mujoco
from rover_opt.rover.dynamics import GRAVITY, RoverModel

CONTROL_STEPS = 5        # MuJoCo steps per control update (1 kHz at 2e-4 s)
FRAME_DT = 0.04          # s between recorded poses (animation)
MU_MARGIN = 0.2          # MuJoCo friction above the planar μ (the QP drives a wheel to μ·N)


@dataclass
class MujocoRun:
    """A validation run: summary, per-sample series, recorded poses and the planar run."""

    summary: dict
    series: pd.DataFrame
    frames: dict
    planar: pd.DataFrame
    export: MujocoExport


def static_loads(model: RoverModel, theta: np.ndarray | None = None, **export_options: Any
                 ) -> tuple[np.ndarray, np.ndarray, float, MujocoExport]:
    """Settled MuJoCo wheel loads at the route's start against the planar statics.

    Parameters
    ----------
    model : RoverModel
    theta : ndarray, optional
        Parameter values (default: the description's).
    **export_options
        Passed to :func:`rover_opt.export.mjcf.export_mujoco`.

    Returns
    -------
    mujoco_N, planar_N : ndarray
        Per physical wheel (the order of ``export.wheels``), N; the planar load of a pair is
        split evenly.
    weight : float
        The rover's weight, N.
    export : MujocoExport
    """
    mujoco = import_mujoco()
    th = model.theta0 if theta is None else np.asarray(theta, dtype=float)
    ex = export_mujoco(model, th, **export_options)
    rig = Rig(mujoco, model, ex)
    return rig.settle(), rig.planar_statics(model, th), ex.total_mass * GRAVITY, ex


def _planar_velocities(model: RoverModel, ex: MujocoExport, th: np.ndarray, c: np.ndarray,
                       u: float) -> dict[str, float]:
    """MuJoCo joint velocities of the planar state ``c`` moving at ``u`` (m/s)."""
    kin, R = model.kin, model.rover
    G = kin.rates(c, th)
    h = 1e-6
    Pp, Pm = kin.positions(c + h * G, th), kin.positions(c - h * G, th)
    v = (Pp[ex.root_point] - Pm[ex.root_point]) / (2 * h) * u
    rate = {a: float(G[model.nw + i]) * u for i, a in enumerate(R.angles)}
    out = {"root_x": float(v[0]), "root_z": float(v[1])}
    for a, joints in ex.angle_joints.items():
        for jn, parent in joints:
            out[jn] = rate[a] - (rate[parent] if parent else 0.0)
    t = model.evaluate(c, th)
    for w in ex.wheels:
        out[w.joint] = float(t.E[w.index]) * u
    return out


def validate_mujoco(model: RoverModel, theta: np.ndarray | None = None,
                    speed: float | None = None, torques: str = "qp", mu: float | None = None,
                    step: float = 1e-3, progress: bool = False, **export_options: Any
                    ) -> MujocoRun:
    """Drive the rover in MuJoCo over its route and compare with the planar model.

    Parameters
    ----------
    model : RoverModel
    theta : ndarray, optional
        Parameter values (default: the description's).
    speed : float, optional
        Drive speed of the reference wheel, m/s (default: the description's).
    torques : {'qp', 'equal'}
        Feed-forward torques: the eq. 69 traction QP's or equal torques.
    mu : float, optional
        MuJoCo's friction coefficient (default: the planar μ + 0.2: the QP drives a wheel's
        traction to exactly μ·N, which soft contact would let slip).
    step : float
        Spacing of the planar run's reference position, m.
    **export_options
        Passed to :func:`rover_opt.export.mjcf.export_mujoco` (``solref``, ``ground_step``, …;
        ``contact`` defaults to 'planes', a contact plane per wheel).

    Returns
    -------
    MujocoRun
        ``summary`` keys: normal_force_error_pct_of_weight {median, p90, p99, max} (|N_mujoco −
        N_planar| per physical wheel over the drive, % of the rover's weight),
        static_error_pct_of_weight (largest over the wheels at rest), max_slip_speed_m_s,
        closure_error_max_m, speed_error_max_m_s and speed_error_outside_contacts_max_m_s
        (|u − u_plan| farther than ``contact_window_s`` from every wheel's first contact,
        ``first_contacts_s``), wall_seconds (the MuJoCo drive), planar_seconds (the planar
        inverse run of the same crossing), and what was run (``contact``, ``tyre``).
    """
    mujoco = import_mujoco()
    if torques not in ("qp", "equal"):
        raise ValueError(f"torques must be 'qp' or 'equal', got {torques!r}")
    R = model.rover
    th = model.theta0 if theta is None else np.asarray(theta, dtype=float)
    u_ref = R.drive.speed if speed is None else float(speed)
    mu_mj = R.ground.mu + MU_MARGIN if mu is None else float(mu)

    t0 = time.perf_counter()
    inv = inverse_dynamics(model, th, speed=u_ref, step=step, progress=progress)
    planar_seconds = time.perf_counter() - t0
    pl = inv.data
    tag = "qp" if torques == "qp" else "eq"
    sigma = pl["sigma"].to_numpy()
    tau_pl = np.column_stack([pl[f"tau_{tag}_{w}"] for w in R.wheel_names])
    N_pl = np.column_stack([pl[f"N_{tag}_{w}"] for w in R.wheel_names])
    root_angle = R.wheels[R.root_index].carrier
    pitch_pl = pl[root_angle].to_numpy()

    export_options.setdefault("contact", "planes")
    ex = export_mujoco(model, th, mu=mu_mj, span=(float(inv.route.xs[0]),
                                                   float(inv.route.xs[-1])), **export_options)
    # The plan by position: the reference wheel's path parameter → σ → the planar columns.
    plan = Plan(pl["x_ref"].to_numpy(), sigma,
                {**{f"tau_{j}": tau_pl[:, j] for j in range(len(R.wheels))},
                 **{f"N_{j}": N_pl[:, j] for j in range(len(R.wheels))}, "pitch": pitch_pl})
    # Each wheel's first contact with a feature, where its planar contact normal tilts.
    tilt = np.column_stack([np.abs(np.arcsin(np.clip(np.interp(
        pl[f"x_{w}"].to_numpy(), ex.path.s, ex.path.normal[:, 0]), -1, 1)))
        for w in R.wheel_names])
    contacts_sigma = first_contacts(tilt, sigma)
    sim = Rig(mujoco, model, ex)
    m, d = sim.m, sim.d
    weight = ex.total_mass * GRAVITY
    qadr, vadr, spin_v = sim.qadr, sim.vadr, sim.spin_v
    counts, windex, nwp = sim.counts, sim.windex, sim.nwp
    wheel_contacts, ref_speed, command = sim.wheel_contacts, sim.ref_speed, sim.command
    site_ids = sim.site_ids
    loops = [(site_ids[a], site_ids[b]) for a, b in ex.loops]
    pitch_adr = qadr["root_pitch"]
    diff = ex.differential
    mo = R.motors

    # 1. At rest at the start pose, wheels braked: the static loads.
    N_static_mj = sim.settle()
    N_static_pl = sim.planar_statics(model, th)
    static_err = float(np.max(np.abs(N_static_mj - N_static_pl)) / weight * 100)

    # 2. The planar start velocities, then the drive.
    for jn, v in _planar_velocities(model, ex, th, ex.c_start, u_ref).items():
        d.qvel[vadr[jn]] = v
    mujoco.mj_forward(m, d)  # the body velocities the speed loop reads
    d.time = 0.0
    T_planar = float(sigma[-1] / u_ref)
    t_max = 2 * T_planar + 5.0
    n_ctrl = int(t_max / (m.opt.timestep * CONTROL_STEPS))
    loop = SpeedLoop(R.drive.kp, R.drive.ki, mo.stall_torque)
    rows: dict[str, list] = {k: [] for k in ("t", "sigma", "u", "pitch_mj", "pitch_pl",
                                              "closure_m")}
    for k in range(nwp):
        rows[f"N_mj_{ex.wheels[k].body}"] = []
        rows[f"N_pl_{ex.wheels[k].body}"] = []
        rows[f"slip_{ex.wheels[k].body}"] = []
        rows[f"tau_{ex.wheels[k].body}"] = []
        rows[f"x_{ex.wheels[k].body}"] = []
    frames: dict[str, list] = {"t": [], "sigma": [], "qpos": [], "sites": []}
    site_names = list(site_ids)
    diff_max = 0.0
    next_frame = 0.0
    bar = Progress(100, "MuJoCo drive", enabled=progress, unit="%")
    wall0 = time.perf_counter()
    reached = False
    dt_c = m.opt.timestep * CONTROL_STEPS
    u_next = ref_speed()
    ref_k = np.array(sim.ref_k)
    # Where the rover is: its reference wheel's place on the planar path (the planes are placed
    # from the same projection), not the time or the integrated speed.
    sim.locate()
    s_mj = plan.sigma_at(float(np.mean(sim.wheel_s[ref_k])))
    for _ in range(n_ctrl):
        u = u_next
        e = u_ref - u
        tau_ff = np.array([plan.at(s_mj, f"tau_{j}") for j in windex]) / counts
        command(loop.torques(e, tau_ff, sim.torque_limit(), dt_c))
        tau_now = d.ctrl * mo.stall_torque - mo.stall_torque * d.qvel[spin_v] / mo.no_load_speed
        sim.step(CONTROL_STEPS, place=False)
        if not np.all(np.isfinite(d.qpos)):  # MuJoCo diverged: keep the finite samples only
            break
        u_next = ref_speed()  # also reads the wheel velocities wheel_contacts uses
        sim.locate()          # the planes for the next control step, and the σ reached
        s_mj = plan.sigma_at(float(np.mean(sim.wheel_s[ref_k])))
        if diff is not None:
            diff_max = max(diff_max, abs(float(d.qpos[qadr[diff[0]]] + d.qpos[qadr[diff[1]]])))
        N, slip = wheel_contacts(fresh=False)
        rows["t"].append(d.time)
        rows["sigma"].append(s_mj)
        rows["u"].append(u)
        rows["pitch_mj"].append(float(d.qpos[pitch_adr]) + ex.ref_angles[root_angle])
        rows["pitch_pl"].append(plan.at(s_mj, "pitch"))
        rows["closure_m"].append(max((float(np.linalg.norm(d.site_xpos[a] - d.site_xpos[b]))
                                      for a, b in loops), default=0.0))
        for k in range(nwp):
            b = ex.wheels[k].body
            rows[f"N_mj_{b}"].append(N[k])
            rows[f"N_pl_{b}"].append(plan.at(s_mj, f"N_{windex[k]}") / counts[k])
            rows[f"slip_{b}"].append(slip[k])
            rows[f"tau_{b}"].append(float(tau_now[k]))
            rows[f"x_{b}"].append(float(d.xpos[sim.body_w[k]][0]))
        if d.time >= next_frame:
            next_frame += FRAME_DT
            frames["t"].append(d.time)
            frames["sigma"].append(s_mj)
            frames["qpos"].append(d.qpos.copy())
            frames["sites"].append(d.site_xpos[:, [0, 2]].copy())
        bar(int(100 * min(s_mj / sigma[-1], 1.0)))
        if s_mj >= sigma[-1]:
            reached = True
            break
    bar.close()
    wall = time.perf_counter() - wall0
    series = pd.DataFrame(rows)
    err = np.concatenate([np.abs(series[f"N_mj_{w.body}"] - series[f"N_pl_{w.body}"])
                          for w in ex.wheels]) / weight * 100
    slips = np.concatenate([series[f"slip_{w.body}"] for w in ex.wheels])
    slip_max = float(slips.max())
    pitch_err = float(np.max(np.abs(series["pitch_mj"] - series["pitch_pl"])))
    # When MuJoCo's rover reached each first contact (σ only grows past it on the route).
    t_arr, s_arr = series["t"].to_numpy(), series["sigma"].to_numpy()
    t_contacts = [float(t_arr[np.argmax(s_arr >= sc)]) for sc in contacts_sigma
                  if len(s_arr) and s_arr.max() >= sc]
    calm = outside_windows(t_arr, t_contacts)
    du = np.abs(series["u"].to_numpy() - u_ref)
    summary = {
        "rover": R.name, "terrain": model.terrain.name, "speed_m_s": u_ref,
        "torques": torques, "mu_planar": R.ground.mu, "mu_mujoco": mu_mj,
        "timestep_s": float(m.opt.timestep), "control_rate_hz": 1 / dt_c,
        "track_m": ex.track, "total_mass_kg": ex.total_mass,
        "filler_mass_kg": ex.filler_mass, "physical_wheels": nwp,
        "reached_end": reached, "sim_time_s": float(d.time),
        "normal_force_error_pct_of_weight": {
            "median": float(np.median(err)), "p90": float(np.percentile(err, 90)),
            "p99": float(np.percentile(err, 99)), "max": float(err.max())},
        "static_error_pct_of_weight": static_err,
        "static_loads_N": {w.body: float(N_static_mj[k]) for k, w in enumerate(ex.wheels)},
        "static_loads_planar_N": {w.body: float(N_static_pl[k])
                                  for k, w in enumerate(ex.wheels)},
        "max_slip_speed_m_s": slip_max,
        "slip_speed_p99_m_s": float(np.percentile(slips, 99)),
        "closure_error_max_m": float(series["closure_m"].max()),
        "pitch_error_max_deg": math.degrees(pitch_err),
        "speed_error_max_m_s": float(np.max(du)),
        "speed_error_outside_contacts_max_m_s": float(np.max(du[calm])) if calm.any()
        else float("nan"),
        "first_contacts_s": t_contacts, "contact_window_s": CONTACT_WINDOW,
        "contact": ex.contact,
        "tyre": None if R.tyre is None else {"stiffness_N_m": R.tyre.stiffness,
                                             "damping_N_s_m": R.tyre.damping},
        "planar_qp_feasible_everywhere": bool(pl[f"feasible_{tag}"].all()),
        "wall_seconds": wall, "planar_seconds": planar_seconds,
        "mujoco_version": mujoco.__version__,
    }
    if diff is not None:  # |q_left + q_right|: how far the soft equality gave
        summary["differential_residual_max_rad"] = diff_max
    fr = {"t": np.array(frames["t"]), "sigma": np.array(frames["sigma"]),
          "qpos": np.array(frames["qpos"]), "sites": np.array(frames["sites"]),
          "site_names": np.array(site_names)}
    fr.update(planar_frames(model, th, inv.route, fr["sigma"]))
    return MujocoRun(summary, series, fr, pl, ex)


def planar_frames(model: RoverModel, th: np.ndarray, route: Route, sigmas: np.ndarray
                  ) -> dict[str, np.ndarray]:
    """The planar poses at arc lengths ``sigmas`` and the ground under them, for drawing.

    Parameters
    ----------
    model : RoverModel
    th : ndarray
        Parameter values.
    route : Route
        The assembled route (``simulate.build_route``); its coordinates are interpolated.
    sigmas : ndarray (frames,)
        Arc lengths of the reference wheel's centre, m.

    Returns
    -------
    dict
        ``planar_points`` (point names), ``planar_pos`` (frames × points × 2, m),
        ``radius`` (the wheel radius, m), ``ground_x`` and ``ground_y`` (the ground
        polyline under the frames, m).
    """
    C = np.column_stack([np.interp(sigmas, route.sigma, route.C[:, i])
                         for i in range(route.C.shape[1])])
    kin = model.kin
    names = kin.point_names
    # One mapped call over the frames: P is 2 × (frames · points), frame after frame.
    P = np.asarray(kin.points_fun.map(len(C))(c=C.T, theta=th)["P"])
    pos = P.T.reshape(len(C), len(names), 2)
    lo = float(pos[..., 0].min()) - 0.4
    hi = float(pos[..., 0].max()) + 0.4
    if model.terrain.smooth:
        gx = np.linspace(lo, hi, 1200)
        gy = model.terrain.heights(gx)
    else:
        gx, gy = model.terrain.polyline(lo, hi)
    r = float(th[model.rover.parameter_names.index(model.rover.wheel_radius)])
    return {"planar_points": np.array(names), "planar_pos": pos, "radius": np.array(r),
            "ground_x": gx, "ground_y": gy}


def write_validation(run: MujocoRun, model: RoverModel, out: str | Path, force: bool = False
                     ) -> Path:
    """Write a run folder: summary.json, series.csv (MuJoCo and planar per sample),
    planar.csv, model.xml, rover.yaml, frames.npz (poses for ``rover-opt animate``) and
    validation.png.

    Parameters
    ----------
    run : MujocoRun
        Of :func:`validate_mujoco`.
    model : RoverModel
        The rover it ran.
    out : str or Path
        The run folder (written whole, or not at all).
    force : bool
        Replace a run folder that rover-opt made.

    Returns
    -------
    Path
        The folder.
    """
    # matplotlib loads only when a run is written, not for the export or a bare run
    from rover_opt.plots.report import mujoco_figures

    final = Path(out)
    with staged_folder(final, RunOwner("validate-mujoco", model.rover.name), force) as tmp:
        (tmp / "model.xml").write_text(run.export.xml)
        (tmp / "rover.yaml").write_text(yaml.safe_dump(model.rover.to_dict(), sort_keys=False))
        run.series.to_csv(tmp / "series.csv", index=False)
        run.planar.to_csv(tmp / "planar.csv", index=False)
        np.savez_compressed(tmp / "frames.npz", **run.frames)
        mujoco_figures(run.series, run.export, run.summary, tmp / "validation.png")
        (tmp / "summary.json").write_text(json.dumps(run.summary, indent=2))
    return final


# Rig and import_mujoco (mujoco_rig) are part of the validation's interface, as before.
__all__ = ["MujocoRun", "Rig", "import_mujoco", "static_loads", "validate_mujoco",
           "write_validation"]
