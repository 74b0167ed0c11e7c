"""Running a comparison (:func:`run_compare`): every study of the compare file, inline or in
worker processes, then every design scored (climb heights, the worst state on ``draw_on``)
and tabulated on every metric: compare.csv, compare.png, worst_states.png and summary.json,
staged and renamed into place when everything has finished."""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from rover_opt.analysis.climb import climb_height
from rover_opt.analysis.friction import friction_profile
from rover_opt.analysis.soil import run_soil_traverse
from rover_opt.core.errors import ArgumentError, ConfigError, RoverOptError, WorkerFailed
from rover_opt.core.runs import RunOwner, atomic_write, staged_folder
from rover_opt.design.compare.spec import (
    BETTER,
    CLIMB_COLUMNS,
    CLIMB_STEP,
    COURSE_COLUMNS,
    DRAW_STEP,
    SOIL_COLUMNS,
    CompareSpec,
    Run,
    load_compare,
    write_inputs,
)
from rover_opt.design.parallel import MAX_WORKERS, make_executor
from rover_opt.design.study import StudySummary, load_study, run_study
from rover_opt.design.study.result import strict_json
from rover_opt.design.verify import METRIC_NAMES
from rover_opt.ground.terrain_file import load_terrain
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.rover_file import load_rover

log = logging.getLogger("rover_opt")



@dataclass
class CompareResult:
    """The metrics table (per rover its initial design first, then one row per study), the
    run folder, whether every study is optimal, each study's status, and why each study that
    is not optimal is not (its solver status and binding constraints or violations)."""

    table: pd.DataFrame
    folder: Path
    success: bool
    statuses: dict[str, str]
    reasons: dict[str, str] = field(default_factory=dict)


# ---- jobs (run inline or in worker processes) ------------------------------------------------

def _study_job(arg: tuple[str, str, bool, bool]) -> dict:
    path, out, quick, progress = arg
    res = run_study(path, out=out, quick=quick, progress=progress)
    return {"summary": res.summary, "status": res.status}


def _score_job(arg: dict) -> dict:
    """The climb heights of a design file and its worst state (largest μ_req with optimal
    torques) on a terrain."""
    rover = load_rover(arg["rover_file"])
    out: dict[str, Any] = {"errors": []}
    c = arg.get("climb")
    if c is not None:
        try:
            res = climb_height(rover, mu=c["mu"], speed=c["speed"], tol=c["tol"],
                               step=CLIMB_STEP)
            out["climb"] = res.as_dict()
        except RoverOptError as e:  # the design keeps its row, without climb heights
            out["errors"].append(f"climb: {e}")
    so = arg.get("soil")
    if so is not None:
        try:
            model = RoverModel(rover, load_terrain(so["terrain"], arg["terrain_radius"]))
            sm = run_soil_traverse(model, None, so["speed"], so["step"]).summary
            opt = sm["optimal"]
            out["soil"] = {"crosses_optimal": opt["feasible"],
                           "crosses_equal": sm["equal"]["feasible"],
                           "energy_J": opt["energy_J"] if opt["energy_J"] is not None
                           else math.inf,
                           "energy_J_per_m": opt["energy_J_per_m"]
                           if opt["energy_J_per_m"] is not None else math.inf,
                           "max_sinkage_m": opt["max_sinkage_m"]["value"],
                           "max_slip": opt["max_slip"]["value"],
                           "stuck_because": opt["stuck_because"]}
        except RoverOptError as e:
            out["errors"].append(f"soil: {e}")
    w = arg.get("worst")
    if w is not None:
        try:
            if w["overrides"]:
                rover = rover.with_parameters(**w["overrides"])
            # The scenario's radius if it overrides it (as the study built its ground).
            radius = w["overrides"].get(rover.wheel_radius, arg["terrain_radius"])
            model = RoverModel(rover, load_terrain(w["terrain"], radius))
            prof = friction_profile(model, speed=w["speed"], step=DRAW_STEP, N_min=w["N_min"])
            mu, s, i = prof.worst("optimal")
            out["worst"] = {"terrain_name": w["name"], "terrain": w["terrain"],
                            "overrides": w["overrides"], "speed_m_s": w["speed"],
                            "terrain_radius_m": radius,
                            "mu_required_optimal": mu, "s": s, "state": prof.kind[i],
                            "c": prof.states[i].tolist(),
                            "exact_path": model.exact or w["speed"] == 0,
                            "position": model.kin.position_name}
        except RoverOptError as e:
            out["errors"].append(f"worst state on {w['name']}: {e}")
    return out


# ---- the run ----------------------------------------------------------------------------------

def run_compare(spec: str | Path, out: str | Path | None = None, force: bool = False,
                quick: bool = False, progress: bool = True, workers: int = 1) -> CompareResult:
    """Run every study a compare file asks for and tabulate every design on every metric.

    Parameters
    ----------
    spec : str or Path
        The compare file (see the module docstring; studies are paths relative to it).
    out : str or Path, optional
        The run folder (default ``runs/<name>``).
    force : bool
        Replace an existing run folder.
    quick : bool
        The studies' quick settings and a coarser climb tolerance (for CI).
    progress : bool
        Progress bars (with one worker) and messages.
    workers : int
        Processes that run studies and scores side by side (1: in this process).

    Returns
    -------
    CompareResult
        ``success`` only when every study is 'optimal'.

    Notes
    -----
    The whole folder (compare.csv, compare.png, worst_states.png when designs are drawn,
    summary.json, ``inputs/`` with the rovers and studies as run, one folder per study) is
    staged and renamed into place only when everything has finished, so a failed or
    interrupted run leaves an older folder as it was.
    """

    if isinstance(workers, bool) or not isinstance(workers, int) or \
            not 1 <= workers <= MAX_WORKERS:
        raise ArgumentError("workers", f"must be an integer in [1, {MAX_WORKERS}], got "
                            f"{workers!r}")
    c = load_compare(spec, quick)
    folder = Path(out) if out else Path("runs") / c.name
    owner = RunOwner("compare", c.name)
    ex = make_executor("pool", workers)
    with staged_folder(folder, owner, force) as tmp:
        try:
            table, summary = _run(c, tmp, ex, quick, progress and workers == 1)
            _write(c, tmp, table, summary)
        except BaseException:
            # Ctrl-C or a failure: the workers stop before the partial folder is removed
            # (a worker still writing into it would make it again).
            ex.close(kill=True)
            raise
    ex.close()
    statuses = summary["statuses"]
    return CompareResult(table, folder, all(s == "optimal" for s in statuses.values()), statuses,
                         summary["not_optimal_because"])


def _run(c: CompareSpec, tmp: Path, ex: Any, quick: bool, progress: bool
         ) -> tuple[pd.DataFrame, dict]:
    inputs = tmp / "inputs"
    write_inputs(inputs, c.files)
    pending: dict[Any, tuple[str, Any]] = {}
    queue: list[tuple[str, Any, Any]] = []
    for r in c.runs:
        queue.append(("study", r, (str(inputs / r.file), str(tmp / r.folder), quick, progress)))
    studies: dict[str, dict] = {}
    scores: dict[tuple[str, str], dict] = {}
    loaded = {r.folder: load_study(inputs / r.file, quick)[0] for r in c.runs}
    scored_initial: set[str] = set()
    # A fixed total from the start: every study, and when anything is scored each rover's
    # initial design and each study's design (one that wrote none counts as done unscored).
    scoring = c.climb is not None or c.draw_on is not None or c.soil is not None
    n_jobs = len(c.runs) + (len({r.rover for r in c.runs}) + len(c.runs) if scoring else 0)
    done = 0

    def score_arg(r: Run, rover_file: Path, summary: StudySummary) -> dict | None:
        climb = None if c.climb is None else {"mu": c.climb.mu, "speed": c.climb.speed,
                                              "tol": c.climb.tol}
        worst = _worst_arg(c, loaded[r.folder], summary, c.rovers[r.rover]["wheel_radius_m"])
        soil = None if c.soil is None else {"terrain": c.soil.terrain, "speed": c.soil.speed,
                                            "step": c.soil.step}
        if climb is None and worst is None and soil is None:
            return None
        # A terrain in wheel radii is the one the study ran on: built with the radius of the
        # rover as studied (not a design's, which a study may have changed).
        return {"rover_file": str(rover_file), "climb": climb, "worst": worst, "soil": soil,
                "terrain_radius": c.rovers[r.rover]["wheel_radius_m"]}

    while queue or pending:
        while queue and len(pending) < ex.workers:
            kind, r, arg = queue.pop(0)
            fn = _study_job if kind == "study" else _score_job
            pending[ex.submit(fn, arg)] = (kind, r)
        for f in ex.wait(set(pending)):
            kind, r = pending.pop(f)
            try:
                res = f.result()  # a worker's error is raised here, as in this process
            except (KeyboardInterrupt, RoverOptError):
                raise
            except Exception as e:  # a killed worker or a crash inside one
                what = f"study {r.folder}" if kind == "study" else f"scoring {r[0]} {r[1]}"
                raise WorkerFailed(f"{what} failed in its worker ({type(e).__name__}: {e}); "
                                   "nothing was written") from None
            done += 1
            if kind == "study":
                s = res["summary"]  # a StudySummary
                studies[r.folder] = res
                log.info("[%s] %d/%d %s %s: %s (%d iterations, %.0f s)", c.name, done, n_jobs,
                         r.rover, r.design, res["status"], s.iterations, s.wall_seconds)
                jobs = []
                if r.rover not in scored_initial:
                    scored_initial.add(r.rover)
                    jobs.append(((r.rover, "initial"), inputs / r.rover_file))
                design = tmp / r.folder / "design.yaml"
                if design.is_file():
                    jobs.append(((r.rover, r.design), design))
                elif scoring:
                    done += 1
                    log.info("[%s] %d/%d %s %s: no design to score", c.name, done, n_jobs,
                             r.rover, r.design)
                for key, file in jobs:
                    arg = score_arg(r, file, s)
                    if arg is not None:
                        queue.append(("score", key, arg))
            else:
                scores[r] = res
                log.info("[%s] %d/%d scored %s %s", c.name, done, n_jobs, *r)
                for e in res["errors"]:
                    log.warning("[%s] %s %s: %s", c.name, *r, e)
    return _table(c, studies, scores)


def _worst_arg(c: CompareSpec, study: Any, summary: StudySummary, radius: float
               ) -> dict | None:
    """Where a design is drawn: the terrain ``draw_on`` names (a scenario of the course, with
    its parameter overrides, or the study's one terrain); None if nothing is drawn."""
    if c.draw_on is None:
        return None
    per = summary.per_terrain
    if per is None:
        name = load_terrain(study.terrain_path, radius).name
        per = {name: {"terrain": str(study.terrain_path), "overrides": {}}}
    if c.draw_on not in per:
        raise ConfigError(c.source, "draw_on", f"{c.draw_on!r} is not a terrain of study "
                          f"{study.name}; its terrains: {', '.join(per)}")
    sc = per[c.draw_on]
    return {"terrain": sc["terrain"], "overrides": {
        k: v for k, v in sc["overrides"].items() if k not in ("mu", "N_min")},
        "N_min": sc["overrides"].get("N_min", study.limits.N_min),
        "speed": study.speed, "name": c.draw_on}


def _table(c: CompareSpec, studies: dict[str, dict], scores: dict) -> tuple[pd.DataFrame, dict]:
    rows, statuses, worst = [], {}, {}
    seen: set[str] = set()
    for r in c.runs:
        s = studies[r.folder]["summary"]
        statuses[r.folder] = studies[r.folder]["status"]
        if r.rover not in seen:
            seen.add(r.rover)
            rows.append(_row(c, r.rover, "initial", "-", s, "initial",
                             scores.get((r.rover, "initial"))))
            worst[f"{r.rover}/initial"] = scores.get((r.rover, "initial"), {}).get("worst")
        rows.append(_row(c, r.rover, r.design, statuses[r.folder], s, "optimized",
                         scores.get((r.rover, r.design))))
        worst[f"{r.rover}/{r.design}"] = scores.get((r.rover, r.design), {}).get("worst")
    cols = ["rover", "design", "status", *METRIC_NAMES, *COURSE_COLUMNS] + (
        list(CLIMB_COLUMNS) if c.climb is not None else []) + (
        list(SOIL_COLUMNS) if c.soil is not None else [])
    table = pd.DataFrame(rows)[cols]
    climbs = {f"{k[0]}/{k[1]}": v["climb"] for k, v in scores.items() if "climb" in v}
    errors = {f"{k[0]}/{k[1]}": v["errors"] for k, v in scores.items() if v["errors"]}
    because = {r.folder: "; ".join(studies[r.folder]["summary"].reasons()) for r in c.runs
               if statuses[r.folder] != "optimal"}
    summary = {"name": c.name, "statuses": statuses, "not_optimal_because": because,
               "rovers": c.rovers,
               "score_errors": errors,
               "climb": None if c.climb is None else {
                   "mu": c.climb.mu, "speed_m_s": c.climb.speed, "tol_m": c.climb.tol,
                   "step_m": CLIMB_STEP, "results": climbs},
               "soil": None if c.soil is None else {
                   "terrain": c.soil.terrain, "speed_m_s": c.soil.speed, "step_m": c.soil.step,
                   "results": {f"{k[0]}/{k[1]}": v["soil"] for k, v in scores.items()
                               if "soil" in v}},
               "worst_states": {k: v for k, v in worst.items() if v is not None},
               "draw_on": c.draw_on, "table": rows}
    return table, summary


def _row(c: CompareSpec, rover: str, design: str, status: str, summary: StudySummary,
         which: str,
         score: dict | None) -> dict:
    """A table row: the study's re-run metrics of one design (``which``: initial or
    optimized), the course totals and the climb heights."""
    metrics = getattr(summary, which)
    row: dict[str, Any] = {"rover": rover, "design": design, "status": status,
                           **{k: _float(metrics[k]) for k in METRIC_NAMES}}
    # The course driven once: energies summed, and over the summed distances (a single
    # terrain: its own values).
    per = [v[which] for v in (summary.per_terrain or {}).values()] or [metrics]
    energy = sum(_float(m["energy_J"]) for m in per)
    rates = [_float(m["energy_J_per_m"]) for m in per]
    dist = sum(_float(m["energy_J"]) / q if q else math.nan for m, q in zip(per, rates,
                                                                             strict=True))
    row["course_energy_J"] = energy
    row["course_energy_J_per_m"] = energy / dist if dist else math.nan
    if c.climb is not None:
        cl = (score or {}).get("climb")
        for col, mode in zip(CLIMB_COLUMNS, ("optimal", "equal"), strict=True):
            row[col] = cl[mode]["height_over_r"] if cl else math.nan  # nan: no design to climb
    if c.soil is not None:
        so = (score or {}).get("soil")
        vals = (float(so["crosses_optimal"]), float(so["crosses_equal"]), so["energy_J"],
                so["energy_J_per_m"], _float(so["max_sinkage_m"]) * 1e3,
                _float(so["max_slip"])) if so else \
            (math.nan,) * len(SOIL_COLUMNS)
        row.update(zip(SOIL_COLUMNS, vals, strict=True))
    return row


def _float(v: Any) -> float:
    """A metric as a float (None, as strict JSON would have a NaN, is NaN)."""
    return math.nan if v is None else float(v)


def _write(c: CompareSpec, tmp: Path, table: pd.DataFrame, summary: dict) -> None:
    # plots load matplotlib: only when the figures are drawn
    from rover_opt.plots.report import compare_figure, worst_states_figure

    atomic_write(tmp / "compare.csv", table.to_csv(index=False))
    what = "each topology at its own optimum" if c.topologies else "every design"
    compare_figure(table, tmp / "compare.png", f"{c.name}: {what} on every metric "
                   "(simulator re-run; climb quasi-static)", BETTER)
    if summary["worst_states"]:
        files = {f"{r.rover}/initial": tmp / "inputs" / r.rover_file for r in c.runs}
        files.update({f"{r.rover}/{r.design}": tmp / r.folder / "design.yaml" for r in c.runs})
        worst_states_figure({k: (files[k], v) for k, v in summary["worst_states"].items()},
                            tmp / "worst_states.png", f"{c.name}: each design at its largest "
                            f"friction need (optimal torques) on {c.draw_on}")
    atomic_write(tmp / "summary.json", json.dumps(strict_json(summary), indent=2,
                                                  default=float, allow_nan=False))


__all__ = ["CompareResult", "run_compare"]
