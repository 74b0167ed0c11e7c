"""Pareto fronts by the ε-constraint method, a resumable SQLite store, and parallel execution
in processes (``concurrent.futures``) or on dask.distributed.

Point 0 minimizes objective a; a helper point (index ``points``, kind ``min_b_raw``) minimizes
b; point 1 then minimizes a with b held within 0.1 % of that minimum, so the end of the front
is not dominated; points 2… minimize a subject to b ≤ ε_k with ε_k evenly spaced between the
two ends. Points are dispatched from both ends inward, and each starts from the nearest point
dispatched at least ``workers`` steps before it, a rule that depends on the worker count only,
never on timing: the same command gives the same front on a process pool and on a cluster.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rover_opt.core.errors import ArgumentError, ConfigError, SweepIncomplete, WorkerFailed
from rover_opt.core.runs import (
    RunOwner,
    atomic_write,
    check_writable,
    staged_folder,
    write_owner,
)
from rover_opt.core.util import Progress
from rover_opt.design.nlp import OBJECTIVES
from rover_opt.design.nlp.node import EXTRAS
from rover_opt.design.nlp.soil_rows import SOIL_OBJECTIVES
from rover_opt.design.nlp.transcription import COMPILE_PAYS
from rover_opt.design.nlp.weighting import MAXIMIZED
from rover_opt.design.parallel import EXECUTORS, MAX_WORKERS, make_executor
from rover_opt.design.store import Store, sweep_hash
from rover_opt.design.study import classify, load_study, prepare, study_fingerprint, verify
from rover_opt.design.study.soil import NOT_ON_SOIL

log = logging.getLogger("rover_opt")
METRIC_OF = {"energy": "energy_J", "peak_torque": "peak_torque_Nm",
             "cg_straightness": "cg_straightness_m", "friction_required": "mu_required_optimal",
             "traversal_time": "traversal_time_s", "sinkage": "max_sinkage_m",
             "slip": "max_slip", "drawbar_margin": "min_drawbar_margin"}
_CACHE: dict[tuple, Any] = {}


@dataclass(frozen=True)
class PointTask:
    """One point of a sweep, as sent to a worker (plain data: it crosses processes)."""

    study: str            # path of the study file
    fingerprint: str      # of the study's content: the workers' cache key
    quick: bool
    a: str
    b: str
    index: int
    kind: str             # 'min_a', 'min_b_raw', 'min_b' or 'eps'
    eps: float | None
    warm: np.ndarray | None
    compiled: bool = False  # the NLP's callbacks compiled: decided once, by the parent


def _prepared(task: PointTask):
    """The study's built problem, once per worker process and study content."""
    extras = tuple(o for o in (task.a, task.b) if o in EXTRAS or o == "drawbar_margin")
    key = (task.fingerprint, task.quick, task.compiled, extras)
    if key not in _CACHE:
        st, rover, terrain = load_study(task.study, task.quick)
        if study_fingerprint(st, rover, terrain) != task.fingerprint:
            raise ConfigError(task.study, "<file>", "the study, its rover or its terrain "
                              "changed while the sweep was running; rerun to resume")
        _CACHE[key] = prepare(st, rover, terrain, compiled=task.compiled, extras=extras)
    return _CACHE[key]


def solve_point(task: PointTask) -> dict:
    """Solve one sweep point and verify it with the simulator (runs in a worker process)."""
    t0 = time.perf_counter()
    prep = _prepared(task)
    st, prob = prep.study, prep.problem
    kw = dict(tol=st.tol, max_iter=st.max_iter, x0=task.warm)
    bounds: dict[str, float] = {}
    if task.kind == "min_a":
        weights = {task.a: 1.0}
    elif task.kind == "min_b_raw":
        weights = {task.b: 1.0}
    else:  # 'eps' and 'min_b' (min a with b held near its minimum)
        weights, bounds = {task.a: 1.0}, {task.b: task.eps}
    res = prob.solve(weights, eps_constraints=bounds or None, **kw)
    # On soil the re-run's controller is the one this point's NLP assumes (its aim, and b's
    # bound as its own).
    m, _, _ = verify(prep, res, weights=weights, bounds=bounds)
    return {"index": task.index, "kind": task.kind, "eps": task.eps,
            "status": classify(res, m.feasible), "solver_status": res.status,
            "success": res.success,
            "nlp_a": res.objectives[task.a], "nlp_b": res.objectives[task.b],
            "metrics": m.as_dict(),
            "violations": m.violations[:20], "design": res.design,
            "stats": {**res.stats, "point_seconds": time.perf_counter() - t0},
            "x": res.x}


# ---- the sweep ------------------------------------------------------------------------------

@dataclass
class SweepResult:
    """What :func:`run_pareto` produced.

    Attributes
    ----------
    front : DataFrame
        The ``points`` points of the front (one row each, the store's columns).
    folder : Path
        The run folder: store.sqlite, front.csv, front.png, summary.json.
    n_failed : int
        Front points that are not ``optimal``.
    success : bool
        Every point optimal.
    store : DataFrame
        Every stored row, including the helper point that minimizes b alone.
    summary : dict
        The content of summary.json.
    """

    front: pd.DataFrame
    folder: Path
    n_failed: int
    success: bool
    store: pd.DataFrame | None = None
    summary: dict = field(default_factory=dict)


def dispatch_order(n_eps: int) -> list[int]:
    """ε-point positions 1…n_eps (1 next to the min-a end) from both ends inward."""
    lo, hi, out = 1, n_eps, []
    while lo <= hi:
        out.append(lo)
        if hi != lo:
            out.append(hi)
        lo, hi = lo + 1, hi - 1
    return out


MAX_POINTS = 201


def run_pareto(study_path: str | Path, objectives: tuple[str, str], points: int,
               out: str | Path | None = None, workers: int = 1, executor: str = "pool",
               scheduler: str | None = None, force: bool = False, quick: bool = False,
               progress: bool = True, csv: str | Path | None = None) -> SweepResult:
    """Run (or resume) an ε-constraint sweep and write its run folder.

    Parameters
    ----------
    study_path : str or Path
        The study file (its design, constraints and settings).
    objectives : (str, str)
        a and b: minimize a along the front, with b bounded.
    points : int
        Points on the front (2…201), ends included.
    out : str or Path, optional
        Run folder (default ``runs/pareto-<study>-<a>-<b>``). A folder made by this sweep of
        the same study content is resumed; any other folder is refused unless ``force``.
    workers, executor, scheduler
        Parallel execution: ``pool`` (processes; inline with one worker) or ``dask``.
    force : bool
        Discard what the folder holds and start over.
    csv : str or Path, optional
        Also export every stored row to this CSV file.

    Returns
    -------
    SweepResult

    Raises
    ------
    SweepIncomplete
        The front's end points did not solve (exit code 1).
    WorkerFailed
        A worker died; the finished points stay in the store and a rerun resumes.
    KeyboardInterrupt
        Ctrl-C: workers are stopped at once and nothing of the interrupted points is stored.
    """
    a, b = _check_arguments(objectives, points, workers, executor)
    study, rover, terrain = load_study(study_path, quick)
    if study.scenarios:
        raise ConfigError(study.source, "terrains", "a Pareto sweep of a course (several "
                          "terrains) is not supported yet; sweep one terrain at a time")
    if "friction_required" in (a, b) and study.limits.torques == "equal":
        raise ConfigError(study.source, "torques", "a friction_required sweep is supported with "
                          "torques: optimal (its front reports mu_required_optimal)")
    if "traversal_time" in (a, b) and (study.profile is None
                                       or study.profile.target_time(1.0) is not None):
        raise ConfigError(study.source, "speed", "a traversal_time sweep needs a free speed "
                          "profile whose time is free: speed: {profile: free, max: U} without "
                          "mean or time")
    _check_ground(study, terrain, (a, b))
    fp = study_fingerprint(study, rover, terrain)
    folder = Path(out) if out else Path("runs") / f"pareto-{study.name}-{a}-{b}"
    h = sweep_hash(fp, a, b, points, quick)
    if csv is not None:
        _check_csv(Path(csv))
    owner = RunOwner("pareto", study.name, h)
    resume = check_writable(folder, owner, force, resume=True)
    sweep = _Sweep(study, str(Path(study_path).resolve()), fp, h, (a, b), points, workers,
                   quick, progress)
    ex = make_executor(executor, workers, scheduler)  # before any folder is touched
    try:
        if folder.exists() and any(folder.iterdir()) and not resume:
            # --force on a folder rover-opt made: sweep in a staged folder, and replace the
            # old one only when the front is complete (a Ctrl-C leaves it as it was).
            sweep.resumable = False
            with staged_folder(folder, owner, force=True) as tmp:
                res = sweep.run(tmp, ex)
                write_sweep_outputs(res, study, rover, (a, b), points)
            res.folder = folder
        else:
            folder.mkdir(parents=True, exist_ok=True)
            write_owner(folder, owner)
            res = sweep.run(folder, ex)
            write_sweep_outputs(res, study, rover, (a, b), points)
    except BaseException:
        # Ctrl-C or a failure: stop the workers at once; what they were solving is abandoned,
        # not stored.
        ex.close(kill=True)
        raise
    ex.close()
    if csv:
        atomic_write(csv, res.store.to_csv(index=False))  # last: the run folder is complete
    return res


def _check_ground(study, terrain, objectives: tuple[str, str]) -> None:
    """Refuse a sweep the study's ground cannot carry: a soil objective on rigid ground, or on
    soil an objective the NLP on soil does not build."""
    for o in objectives:
        if terrain.soil is None and o in SOIL_OBJECTIVES:
            raise ArgumentError("objectives", f"{o} is a soft-soil objective, and the terrain "
                                f"{terrain.name!r} of {study.source} is rigid")
        if terrain.soil is not None and o in NOT_ON_SOIL:
            raise ArgumentError("objectives", f"{o} on the soil of {terrain.name!r} "
                                f"({study.source}): {NOT_ON_SOIL[o]}")


def _check_arguments(objectives: Any, points: Any, workers: Any, executor: Any
                     ) -> tuple[str, str]:
    """Refuse bad sweep arguments (from the CLI or from Python) before anything is written."""
    if isinstance(objectives, str) or not isinstance(objectives, (tuple, list)) \
            or len(objectives) != 2 or not all(isinstance(o, str) for o in objectives):
        raise ArgumentError("objectives", f"give two objectives, e.g. ('energy', 'peak_torque'), "
                        f"got {str(objectives)[:60]!r}")
    a, b = objectives
    for o in objectives:
        if o not in OBJECTIVES + SOIL_OBJECTIVES:
            raise ArgumentError("objectives", f"unknown objective {o[:40]!r}; allowed: "
                                f"{', '.join(OBJECTIVES + SOIL_OBJECTIVES)}")
    if a == b:
        raise ArgumentError("objectives", "needs two different objectives")
    for name, v, lo, hi in (("points", points, 2, MAX_POINTS),
                            ("workers", workers, 1, MAX_WORKERS)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ArgumentError(name, f"must be a whole number, got {str(v)[:40]!r}")
        if not lo <= v <= hi:
            raise ArgumentError(name, f"must be from {lo} to {hi}, got {v}")
    if executor not in EXECUTORS:
        raise ArgumentError("executor", f"must be pool or dask, got {str(executor)[:40]!r}")
    return a, b


@dataclass
class _Sweep:
    """One ε-constraint sweep's settings; :meth:`run` fills a store in a folder."""

    study: Any
    path: str
    fp: str
    hash: str
    objectives: tuple[str, str]
    points: int
    workers: int
    quick: bool
    progress: bool
    resumable: bool = True

    def compiled(self, finished: int) -> bool:
        """Whether the workers compile the NLP's callbacks: ``solver.compile``, or under
        ``auto`` whether a worker's share of the points left pays for the compile. One
        decision for every worker, so that a process pool and a cluster (whatever their
        caches hold) run the same code."""
        if self.study.compile != "auto":
            return bool(self.study.compile)
        left = self.points + 1 - finished  # the helper point included
        per = -(-max(left, 0) // max(self.workers, 1))
        return self.study.nodes * per >= COMPILE_PAYS

    def run(self, folder: Path, ex: Any) -> SweepResult:
        study, (a, b), points, quick = self.study, self.objectives, self.points, self.quick
        path, fp = self.path, self.fp
        db = folder / "store.sqlite"
        store = Store(db, self.hash, {"study": path, "objectives": [a, b], "points": points,
                                      "quick": quick, "workers": self.workers})
        done = store.finished()
        if done:
            log.info("[%s] resuming: %d of %d points already in %s", study.name,
                     sum(1 for i in done if i < points), points, db)
            before = store.meta().get("workers")
            if before is not None and before != self.workers:
                log.warning("[%s] the sweep was started with %s workers and resumes with %d: "
                            "the remaining points are warm-started by the new count's rule, and "
                            "the front agrees with an uninterrupted one to the solver's tolerance "
                            "only", study.name, before, self.workers)
        again = "rerun the same command to resume" if self.resumable else \
            "rerun with --force to start again (a forced sweep is staged, not resumed)"
        bar = Progress(points, f"pareto {a}-{b}", enabled=self.progress, unit="pt")
        _report(bar, done, points)
        try:
            def run(tasks: list[PointTask], ready: Callable[[PointTask], bool] | None = None,
                    make: Callable[[int], PointTask] | None = None) -> None:
                running: dict = {}
                queue = list(tasks)
                while queue or running:
                    while queue and len(running) < ex.workers:
                        # The first queued point whose warm-start source has finished.
                        k = next((i for i, t in enumerate(queue) if ready is None or ready(t)),
                                 None)
                        if k is None:
                            break
                        t = queue.pop(k)
                        if make is not None:
                            t = make(t.index)
                        running[ex.submit(solve_point, t)] = t
                    if not running:
                        raise RuntimeError("sweep scheduler stalled")  # a bug, never a result
                    for f in ex.wait(set(running)):
                        t = running.pop(f)
                        try:
                            r = f.result()
                        except (KeyboardInterrupt, ConfigError):
                            raise
                        except Exception as e:  # a killed worker or a crash inside one
                            raise WorkerFailed(
                                f"point {t.index} failed in its worker ({type(e).__name__}: "
                                f"{e}); {len(done)} points had finished; {again}") from None
                        store.put(r)
                        done[r["index"]] = r
                        _report(bar, done, points)

            raw = points  # store index of the helper point that minimizes b alone
            cc = self.compiled(len(done))
            ends = [PointTask(path, fp, quick, a, b, i, k, None, None, cc)
                    for i, k in ((0, "min_a"), (raw, "min_b_raw")) if i not in done]
            run(ends)
            if not (done[0]["success"] and done[raw]["success"]):
                bad = [done[i]["status"] for i in (0, raw)]
                raise SweepIncomplete(f"the front's end points did not solve (min {a}: "
                                      f"{bad[0]}, min {b}: {bad[1]}); nothing to sweep between")
            n_eps = points - 2
            b_hi, b_lo = done[0]["nlp_b"], done[raw]["nlp_b"]
            # Just short of b's best: worse by 0.1 % (below it when b is maximized).
            eps = {1: b_lo + (-1e-3 if b in MAXIMIZED else 1e-3) * abs(b_lo)}
            eps.update({1 + k: b_hi - k * (b_hi - b_lo) / (n_eps + 1)
                        for k in range(1, n_eps + 1)})
            order = [0, raw, 1] + [1 + k for k in dispatch_order(n_eps)]   # store indices
            pos_b = {0: b_hi, raw: b_lo, **eps}

            def source(idx: int) -> int:
                j = order.index(idx)
                allowed = order[: max(2, j - ex.workers + 1)]
                return min(allowed, key=lambda i: (abs(pos_b[i] - pos_b[idx]), i))

            def ready(t: PointTask) -> bool:
                return source(t.index) in done

            def make(idx: int) -> PointTask:
                return PointTask(path, fp, quick, a, b, idx, "min_b" if idx == 1 else "eps",
                                 eps[idx], done[source(idx)]["x"], cc)

            todo = [PointTask(path, fp, quick, a, b, i, "eps", None, None, cc)
                    for i in order[2:] if i not in done]
            run(todo, ready, make)
            everything = store.dataframe()
        finally:
            bar.close()
            store.close()
        front = everything[everything["kind"] != "min_b_raw"].reset_index(drop=True)
        return SweepResult(front, folder, int((front["status"] != "optimal").sum()),
                           bool((front["status"] == "optimal").all()), everything)


def _check_csv(path: Path) -> None:
    """Refuse a ``csv`` that cannot be written, before the sweep rather than after it."""
    if path.is_dir():
        raise ArgumentError("csv", f"{path} is a folder; give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise ArgumentError("csv", f"cannot write into {parent}")


def write_sweep_outputs(res: SweepResult, study, rover, objectives: tuple[str, str],
                        points: int) -> dict:
    """front.csv, front.png and summary.json (last: it says the folder is complete) in the
    run folder; also sets ``res.summary``."""
    from rover_opt.plots.report import pareto_figure  # matplotlib: only when drawn

    a, b = objectives
    table = front_table(res.front, a, b)
    atomic_write(res.folder / "front.csv", table.to_csv(index=False))
    pareto_figure(res.front, rover, METRIC_OF[a], METRIC_OF[b],
                  res.folder / "front.png", f"{study.name}: {a} vs {b} (ε-constraint)")
    summary = {"study": study.name, "objectives": [a, b], "points": points,
               "optimal": int((res.front["status"] == "optimal").sum()),
               "failed": res.n_failed, "monotone": is_monotone(res.front, a, b),
               "statuses": {str(int(i)): s for i, s in zip(res.front["idx"], res.front["status"],
                                                      strict=True)}}
    atomic_write(res.folder / "summary.json", json.dumps(summary, indent=2))
    res.summary = summary
    return summary


def _report(bar: Progress, done: dict, points: int) -> None:
    """Count the front's points (the user's), not the helper that minimizes b alone."""
    front = [r for i, r in done.items() if i < points]
    failed = sum(1 for r in front if r["status"] != "optimal")
    bar.note(f"{failed} failed" if failed else "")
    bar(len(front))


def front_table(front: pd.DataFrame, a: str, b: str) -> pd.DataFrame:
    """The front sorted along objective b, with the verified metrics of both objectives."""
    cols = ["idx", "kind", "eps", "status", METRIC_OF[a], METRIC_OF[b], "nlp_a", "nlp_b"]
    return front[cols + [c for c in front if c.startswith("design_")]].sort_values(
        "nlp_b", ascending=False).reset_index(drop=True)


def is_monotone(front: pd.DataFrame, a: str = "energy", b: str = "peak_torque") -> bool:
    """Along the successful points ordered from the loosest bound on b to the tightest, a must
    not get better (a and b minimized, or maximized when in ``MAXIMIZED``)."""
    sa, sb = (-1.0 if o in MAXIMIZED else 1.0 for o in (a, b))
    ok = front[front["status"] == "optimal"]
    ok = ok.iloc[np.argsort(-sb * ok["nlp_b"].to_numpy(), kind="stable")]
    d = np.diff(sa * ok["nlp_a"].to_numpy())
    return bool(np.all(d >= -1e-6 * max(1.0, float(np.abs(ok["nlp_a"]).max()))))


__all__ = ["PointTask", "SweepResult", "front_table", "is_monotone",
           "run_pareto", "solve_point"]
