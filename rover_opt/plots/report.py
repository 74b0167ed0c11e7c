"""Figures: the paper's Fig. 8 panels and the rover drawn on the terrain."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from rover_opt.core.errors import RoverOptError  # noqa: E402
from rover_opt.ground.terrain import FLAT  # noqa: E402
from rover_opt.ground.terrain_file import load_terrain  # noqa: E402
from rover_opt.plots.scene import (  # noqa: E402, F401  (importers of the drawing helpers)
    _x_span,
    design_snapshots,
    draw_ground,
    draw_rover,
    rover_snapshots,
)
from rover_opt.rover.description import RoverDescription  # noqa: E402
from rover_opt.rover.dynamics import RoverModel  # noqa: E402
from rover_opt.rover.kinematics import Kinematics  # noqa: E402
from rover_opt.rover.rover_file import load_rover  # noqa: E402


def fig8(data: pd.DataFrame, model: RoverModel, path: Path, title: str,
         tags: tuple[str, ...] = ("qp", "eq"), events=None) -> None:
    """Angles, torques, normal and friction forces, friction use, and the eq. 54 terms over
    time (the layout of the paper's Fig. 8)."""
    R = model.rover
    wheels = R.wheel_names
    fig, ax = plt.subplots(3, 2, figsize=(12, 10), sharex=True)
    t = data["t"]
    for a in R.angles:
        ax[0, 0].plot(t, np.degrees(data[a]), label=a)
    ax[0, 0].set_ylabel("angle [deg]")
    styles = {"qp": "-", "eq": "--", "": "-"}

    def col(kind: str, tag: str, w: str) -> str:
        return f"{kind}_{tag}_{w}" if tag else f"{kind}_{w}"

    for k, (kind, label, a) in enumerate([("tau", "torque [N·m]", ax[0, 1]),
                                          ("N", "normal force [N]", ax[1, 0]),
                                          ("f", "friction force [N]", ax[1, 1]),
                                          ("use", "f / (μN)", ax[2, 0])]):
        for tag in tags:
            for i, w in enumerate(wheels):
                y = data[col(kind, tag, w)].replace([np.inf, -np.inf], np.nan)
                if kind == "use":
                    y = y.clip(-2, 2)
                a.plot(t, y, styles[tag], color=f"C{i}",
                       label=f"{w} {tag}".strip() if k == 0 else None)
        a.set_ylabel(label)
    for lim in (-1, 1):
        ax[2, 0].axhline(lim, color="k", lw=0.8, ls=":")
    ax[0, 1].legend(fontsize=7, ncol=2)
    for name in ("M_udot", "N_u2", "gW", "kK"):
        if name in data:
            ax[2, 1].plot(t, data[name], label=name.replace("_", "·"))
    if "u" in data:
        ax[2, 1].plot(t, data["u"] * 100, label="u [cm/s]")
    ax[2, 1].set_ylabel("eq. 54 terms [N]")
    ax[2, 1].legend(fontsize=7)
    ax[0, 0].legend(fontsize=7)
    for a in ax[-1]:
        a.set_xlabel("t [s]")
    if events:
        for t0, t1, _, kind in events:
            for a in ax.ravel():
                a.axvspan(t0, max(t1, t0 + 1e-3), color="red" if kind == "slip" else "orange",
                          alpha=0.15, lw=0)
    for a in ax.ravel():
        a.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def study_figures(model: RoverModel, initial: tuple, optimized: tuple, folder: Path,
                  title: str) -> None:
    """Both rovers on the terrain, torque and normal-force histories, CG paths."""
    (th0, C0, d0), (th1, C1, d1) = initial, optimized
    R = model.rover
    design_snapshots(model, (th0, C0), (th1, C1), folder / "rovers.png", title)

    fig, ax = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    for j, w in enumerate(R.wheel_names):
        ax[0].plot(d0["t"], d0[f"tau_{w}"], "--", color=f"C{j}", label=f"{w} initial")
        ax[0].plot(d1["t"], d1[f"tau_{w}"], "-", color=f"C{j}", label=f"{w} optimized")
        ax[1].plot(d0["t"], d0[f"N_{w}"], "--", color=f"C{j}")
        ax[1].plot(d1["t"], d1[f"N_{w}"], "-", color=f"C{j}")
    ax[0].set_ylabel("torque (traction QP) [N·m]")
    ax[1].set_ylabel("normal force [N]")
    ax[1].set_xlabel("t [s]")
    ax[0].legend(fontsize=7, ncol=4)
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(f"{title}: dashed initial, solid optimized")
    fig.tight_layout()
    fig.savefig(folder / "histories.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(11, 3.5))
    for d, lab, st in ((d0, "initial", "--"), (d1, "optimized", "-")):
        ax.plot(d["cg_x"], d["cg_y"], st, label=f"CG path, {lab}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / "cg.png", dpi=110)
    plt.close(fig)


def speed_profile_figure(model: RoverModel, theta: np.ndarray, C: np.ndarray,
                         series: pd.DataFrame, baseline: tuple[float, pd.DataFrame] | None,
                         forward: pd.DataFrame | None, path: Path, title: str) -> None:
    """A free speed profile: u and u̇ along the route (with the constant speed of the same
    time, and the forward run's tracked speed), above the rover drawn where it goes slowest
    and fastest (and at the ends).

    ``series``: the re-run's per-state table (``x_ref``, ``u``, ``udot``, ``power``);
    ``baseline``: (constant speed m/s, its per-state table); ``forward``: the forward run's
    series (``x_ref``, ``u``)."""
    x, u = series["x_ref"].to_numpy(), series["u"].to_numpy()
    slow, fast = int(np.argmin(u)), int(np.argmax(u))
    fig, ax = plt.subplots(3, 1, figsize=(11, 8.5), sharex=False,
                           gridspec_kw={"height_ratios": [1.2, 0.8, 1.3]})
    ax[0].plot(x, u, "-", color="C0", lw=2, label="optimized profile (re-run)")
    if forward is not None:
        ax[0].plot(forward["x_ref"], forward["u"], ":", color="C1", lw=1.5,
                   label="forward run tracking it")
    if baseline is not None:
        ax[0].axhline(baseline[0], color="0.4", ls="--",
                      label=f"constant {baseline[0]:.3f} m/s (same time)")
    ax[0].plot(x[[slow, fast]], u[[slow, fast]], "o", color="C3")
    ax[0].set_ylabel("u [m/s]")
    ax[0].legend(fontsize=8, loc="best")
    ax[1].plot(x, series["udot"], "-", color="C2", label="u̇")
    ax[1].set_ylabel("u̇ [m/s²]")
    p2 = ax[1].twinx()
    p2.plot(x, series["power"], "-", color="C4", lw=1, alpha=0.7, label="lost power (profile)")
    if baseline is not None:
        p2.plot(baseline[1]["x_ref"], baseline[1]["power"], "--", color="C4", lw=1, alpha=0.7,
                label="lost power (constant)")
    p2.set_ylabel("lost power [W]")
    p2.legend(fontsize=8, loc="upper right")
    ref = model.kin.position_name
    for a in ax[:2]:
        a.grid(alpha=0.3)
        a.set_xlabel(f"{ref} [m]")
    lo, hi = _x_span(model, C, theta)
    draw_ground(ax[2], model.terrain, lo - 0.3, hi + 0.3)
    picks = [(0, "start", "0.6"), (slow, "slowest", "C3"), (fast, "fastest", "C0"),
             (len(C) - 1, "end", "0.6")]
    tops = []
    for i, lab, col in picks:
        draw_rover(ax[2], model.kin, C[i], theta, color=col, alpha=0.9)
        P = model.kin.positions(C[i], theta)
        top = max(p[1] for p in P.values())
        tops.append(top)
        ax[2].annotate(f"{lab}\n{u[i]:.3f} m/s", (float(np.mean([p[0] for p in P.values()])),
                                                     top + 0.05), ha="center", fontsize=8,
                       color=col)
    ax[2].set_aspect("equal")
    ax[2].set_ylim(top=max(tops) + 0.2)  # room for the labels above the highest pose
    ax[2].set_xlabel("x [m]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _silhouette(ax, rover: RoverDescription, theta: np.ndarray) -> bool:
    """The rover at rest on flat ground, drawn small; False if it cannot be assembled."""
    kin = Kinematics(rover, FLAT)
    try:
        c = kin.assemble(0.0, theta)
    except RoverOptError:
        return False
    draw_rover(ax, kin, c, theta, color="C0")
    ax.set_aspect("equal")
    ax.axis("off")
    return True


def pareto_figure(front, rover: RoverDescription, a_metric: str, b_metric: str, path: Path,
                  title: str) -> None:
    """The front (verified metrics), failed points marked, and three designs drawn below."""
    fig = plt.figure(figsize=(10, 8))
    gs = fig.add_gridspec(2, 3, height_ratios=[3, 1])
    ax = fig.add_subplot(gs[0, :])
    ok = front[front["status"] == "optimal"].sort_values(a_metric)
    bad = front[front["status"] != "optimal"]
    ax.plot(ok[a_metric], ok[b_metric], "o-", color="C0", label="optimal (verified)")
    for _, r in ok.iterrows():
        ax.annotate(f"#{int(r['idx'])}", (r[a_metric], r[b_metric]), fontsize=8,
                    xytext=(4, 4), textcoords="offset points")
    if len(bad):
        ax.plot(bad[a_metric], bad[b_metric], "x", color="C3", ms=10, mew=2,
                label="not optimal")
        for _, r in bad.iterrows():
            if np.isfinite(r[a_metric]) and np.isfinite(r[b_metric]):
                ax.annotate(f"#{int(r['idx'])} {r['status']}", (r[a_metric], r[b_metric]),
                            fontsize=7, color="C3")
    ax.set_xlabel(a_metric)
    ax.set_ylabel(b_metric)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    ax.set_title(title)
    names = rover.parameter_names
    picks = sorted({0, len(ok) // 2, len(ok) - 1}) if len(ok) else []
    for k, i in enumerate(picks):
        r = ok.iloc[i]
        th = np.array(list(rover.parameters.values()), dtype=float)
        for n in names:
            if f"design_{n}" in r:
                th[names.index(n)] = r[f"design_{n}"]
        ins = fig.add_subplot(gs[1, k])
        drawn = _silhouette(ins, rover, th)
        ins.set_title(f"#{int(r['idx'])}" + ("" if drawn else " (cannot assemble)"),
                      fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def compare_figure(table, path: Path, title: str, better: dict[str, str] | None = None
                   ) -> None:
    """Every design's metrics side by side: a panel per metric, bars grouped by rover (one
    colour per design); ∞ marks a metric no torques achieve, × a design without a value.
    ``better`` maps a metric to ``'lower'`` or ``'higher'``, said under its panel's title."""
    skip = {"rover", "design", "status"}
    metrics = [c for c in table.columns if c not in skip]
    rovers = list(dict.fromkeys(table["rover"])) if "rover" in table else [""]
    designs = list(dict.fromkeys(table["design"]))
    ncol = min(len(metrics), 5)
    nrow = -(-len(metrics) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.3 * ncol, 3.2 * nrow + 0.8), squeeze=False)
    width = 0.8 / len(designs)
    for ax, m in zip(axes.ravel(), metrics, strict=False):
        labelled: set[str] = set()
        for k, d in enumerate(designs):
            for g, rv in enumerate(rovers):
                sel = table[(table["design"] == d) & ((table["rover"] == rv) if rv else True)]
                if sel.empty:
                    continue
                v = float(sel[m].iloc[0])
                x = g + (k - (len(designs) - 1) / 2) * width
                color = "0.6" if d == "initial" else f"C{k % 10}"
                lab = None if d in labelled else d
                labelled.add(d)
                if math.isfinite(v):
                    ax.bar(x, v, width * 0.95, color=color, label=lab)
                else:
                    ax.bar(x, 0, width * 0.95, color=color, label=lab)
                    ax.text(x, 0, "∞" if v == math.inf else "×", ha="center", va="bottom",
                            fontsize=11)
        ax.set_xticks(range(len(rovers)), rovers, fontsize=8)
        sense = (better or {}).get(m)
        ax.set_title(m + (f"\n({sense} is better {'↓' if sense == 'lower' else '↑'})"
                          if sense else ""), fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    for ax in axes.ravel()[len(metrics):]:
        ax.axis("off")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(designs), fontsize=9)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def worst_states_figure(states: dict, path: Path, title: str) -> None:
    """Each design drawn at its worst state: ``states`` maps 'rover/design' to (the rover
    file, the state as the compare's summary.json gives it); a row per rover."""
    rovers = list(dict.fromkeys(k.split("/")[0] for k in states))
    designs = list(dict.fromkeys(k.split("/", 1)[1] for k in states))
    fig, axes = plt.subplots(len(rovers), len(designs), figsize=(4.6 * len(designs),
                             2.9 * len(rovers) + 0.6), squeeze=False)
    terrains: dict[str, Any] = {}
    for (i, rv), (j, d) in itertools.product(enumerate(rovers), enumerate(designs)):
        ax = axes[i, j]
        key = f"{rv}/{d}"
        if key not in states:
            ax.axis("off")
            continue
        file, w = states[key]
        rover = load_rover(file)
        if w["overrides"]:
            rover = rover.with_parameters(**w["overrides"])
        # A terrain in wheel radii as the study built it (the radius of the rover studied).
        tkey = (w["terrain"], w.get("terrain_radius_m"))
        if tkey not in terrains:
            terrains[tkey] = load_terrain(*tkey)
        kin = Kinematics(rover, terrains[tkey], exact=w.get("exact_path", False))
        th = np.array(list(rover.parameters.values()), float)
        c = np.asarray(w["c"], float)
        P = kin.positions(c, th)
        xs = [P[wh.centre][0] for wh in rover.wheels]
        draw_ground(ax, kin.terrain, min(xs) - 0.25, max(xs) + 0.25)
        draw_rover(ax, kin, c, th, color=f"C{j % 10}" if d != "initial" else "0.4")
        ax.set_aspect("equal")
        ax.set_title(f"{rv}, {d}: μ_req {w['mu_required_optimal']:.3f}\n"
                     f"at {w['position']} = {w['s']:.3f} m ({w['state']})", fontsize=9)
        ax.tick_params(labelsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sensitivity_figure(sens: dict, path: Path, title: str) -> None:
    """Relative design sensitivities (∂J/∂θ)·θ/J of the free parameters, from the bound
    multipliers: nonzero only where a bound is active, it is the objective's relative gain
    per relative relaxation of that bound."""
    params = sens["parameters"]
    names = list(params)
    vals = np.array([params[n]["relative"] for n in names], dtype=float)
    at = [params[n]["at"] for n in names]
    colors = ["C3" if a == "upper bound" else "C0" if a == "lower bound" else "0.6" for a in at]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(names) + 2), 4))
    ax.bar(range(len(names)), vals, color=colors)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel(f"(∂J/∂θ)·θ/J   (J: {sens['objective']})")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in ("C3", "C0", "0.6")]
    ax.legend(handles, ["at its upper bound", "at its lower bound", "interior (zero)"],
              fontsize=7, loc="best")
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def mujoco_figures(series, export, summary: dict, path: Path) -> None:
    """MuJoCo against the planar model along the route: normal force per physical wheel,
    slip speed of the contact points, body pitch and speed."""
    fig, ax = plt.subplots(4, 1, figsize=(11, 10), sharex=True,
                           gridspec_kw={"height_ratios": [3, 1.4, 1.4, 1.2]})
    s = series["sigma"]
    planars = list(dict.fromkeys(w.planar for w in export.wheels))
    for w in export.wheels:
        j = planars.index(w.planar)
        ls = "--" if w.side == "right" else "-"
        ax[0].plot(s, series[f"N_mj_{w.body}"], ls, color=f"C{j}", lw=1,
                   label=f"{w.body} MuJoCo")
        if w.side != "right":
            ax[0].plot(s, series[f"N_pl_{w.body}"], "-", color="k", lw=2.2, alpha=0.35,
                       label="planar" if j == 0 else None)
        ax[1].plot(s, 1e3 * series[f"slip_{w.body}"], ls, color=f"C{j}", lw=1)
    e = summary["normal_force_error_pct_of_weight"]
    ax[0].set_ylabel("normal force per wheel [N]")
    ax[0].set_title(f"{summary['rover']} on {summary['terrain']} at {summary['speed_m_s']} m/s, "
                    f"{summary['torques']} torques: |ΔN| median {e['median']:.2f} %, "
                    f"p90 {e['p90']:.2f} %, p99 {e['p99']:.1f} % of the weight")
    ax[0].legend(fontsize=7, ncol=4)
    ax[1].set_ylabel("slip speed [mm/s]")
    ax[2].plot(s, np.degrees(series["pitch_pl"]), "k-", lw=2.2, alpha=0.35, label="planar")
    ax[2].plot(s, np.degrees(series["pitch_mj"]), "C3-", lw=1, label="MuJoCo")
    ax[2].set_ylabel("body pitch [°]")
    ax[2].legend(fontsize=7)
    ax[3].plot(s, series["u"], "C0-", lw=1)
    ax[3].axhline(summary["speed_m_s"], color="k", lw=1, alpha=0.4)
    ax[3].set_ylabel("speed [m/s]")
    ax[3].set_xlabel("σ: arc length of the reference wheel's centre [m]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
