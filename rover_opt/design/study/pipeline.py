"""A study's pipeline: the model and route, the NLP with backed-off limits, Ipopt, the
simulator's re-run of both designs on the fine grid (:func:`verify`), the status
(:func:`classify`: 'optimal' only when both agree), the summary and the run folder
(:func:`run_study`)."""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rover_opt.analysis.traverse import path_summary
from rover_opt.core.errors import RoverOptError
from rover_opt.core.runs import RunOwner, staged_folder
from rover_opt.core.util import Progress
from rover_opt.design.ensemble import mean_over
from rover_opt.design.nlp import DesignProblem, DesignResult
from rover_opt.design.nlp.course import CourseProblem
from rover_opt.design.nlp.node import EXTRAS
from rover_opt.design.scenario import worst_over
from rover_opt.design.study.fingerprint import study_fingerprint
from rover_opt.design.study.out_of_sample import in_sample, out_of_sample
from rover_opt.design.study.output import write_study_folder
from rover_opt.design.study.result import StudyResult, StudyRuns, StudySummary
from rover_opt.design.study.soil import (
    apply_soil,
    rerun_on_soil,
    rigid_limits,
    soil_control,
    soil_ground,
)
from rover_opt.design.study.spec import Study, load_study
from rover_opt.design.verify import (
    METRIC_NAMES,
    TRACKING_TOL,
    Metrics,
    evaluate_design,
    track_profile,
)
from rover_opt.ground.terrain import Terrain, check_route
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.dynamics import GRAVITY, RoverModel

log = logging.getLogger("rover_opt")

#: The share of the motors' torque–speed limit a free profile leaves to the speed loop.
MOTOR_MARGIN = 0.1


@dataclass
class Prepared:
    """A study's model, initial parameters, route and built NLP."""

    study: Study
    model: RoverModel
    theta0: np.ndarray
    span: tuple[float, float]
    xs: np.ndarray
    problem: DesignProblem


def study_route(study: Study, rover: RoverDescription, terrain: Terrain
                ) -> tuple[RoverModel, np.ndarray, tuple[float, float]]:
    """The model, the initial parameters and the study's route: the default route of the
    initial design widened by ``route_margin`` (m), checked for length and followability."""
    model = RoverModel(rover, terrain)
    th0 = model.theta0.copy()
    names = rover.parameter_names
    for v in study.variables:
        th0[names.index(v.name)] = v.initial
    lo, hi = model.kin.route(th0)
    span = (lo - study.route_margin, hi + study.route_margin)
    check_route(terrain, span, model.param(rover.wheel_radius, th0), str(study.terrain_path))
    return model, th0, span


def prepare(study: Study, rover: RoverDescription, terrain: Terrain,
            compiled: bool | None = None, extras: tuple[str, ...] = (),
            stress: str = "near") -> Prepared:
    """Build the model, the route (:func:`study_route`) and the NLP with back-off limits
    (``compiled``: the NLP's callbacks compiled or not, instead of ``solver.compile``). The
    NLP carries the battery's energy or the mass as rows when the study weights them, bounds
    the mass, or ``extras`` names them (a sweep over them)."""
    model, th0, span = study_route(study, rover, terrain)
    xs = np.linspace(span[0], span[1], study.nodes)
    weight = float(model.cg(c=model.kin.assemble(xs[0], th0), theta=th0)["mass"]) * GRAVITY
    nlp_limits = study.limits.tightened(study.backoff, weight / model.nw)
    if study.profile is not None:
        # A profile is followed by the speed loop, which needs torque to correct with: planned
        # at the motors' braking limit on a descent, a small overspeed lowers that limit and
        # the rover runs away (seen on the reference CEDRA without this margin).
        nlp_limits = dataclasses.replace(nlp_limits, motor_share=1 - MOTOR_MARGIN)
    problem = DesignProblem(model, list(study.variables), xs, study.speed, nlp_limits,
                            study.profile.tightened(study.backoff) if study.profile else None,
                            compiled=study.compile if compiled is None else compiled,
                            extras=tuple(k for k in EXTRAS
                                         if k in study.weights or k in extras),
                            stress=stress,
                            soil=soil_ground(model, study.weights, study.backoff, extras))
    return Prepared(study, model, th0, span, xs, problem)


def verify(prep: Prepared, res: DesignResult, progress: bool = False,
           weights: dict[str, float] | None = None, bounds: dict[str, float] | None = None):
    """Re-run an NLP result through the simulator on the study's fine grid (on soil with the
    controller the NLP's ``weights`` and ε-``bounds`` assume: default the study's weights).

    Returns (metrics, per-state table or None, route or None); a design the simulator cannot
    assemble along the route is a failed verification, not an exception.
    """
    st, model = prep.study, prep.model
    try:
        m, df, rt = evaluate(model, res.theta, st.speed, prep.span,
                             st.nodes * st.verify_factor, st.limits,
                             checks=prep.problem.checks, c0=res.solution.C[0],
                             progress=progress,
                             profile=res.solution.profile if st.profile else None,
                             control=soil_control(st.weights if weights is None else weights,
                                                  bounds, model.rover.ground.max_slip,
                                                  st.backoff))
    except RoverOptError as e:
        return Metrics(*([math.nan] * len(METRIC_NAMES)), feasible=False,
                       violations=[f"re-run failed: {e}"]), None, None
    if st.profile is not None:
        # The profile's own limits, between the nodes too; and can the rover follow it?
        bad = st.profile.violations(df["x_ref"].to_numpy(), df["u"].to_numpy(),
                                    df["udot"].to_numpy(), model.kin.position_name)
        log.info("[%s] forward run: the speed loop tracking the profile", st.name)
        try:
            m.tracking = track_profile(model, res.theta, res.solution.profile, df, rt.C[0],
                                       progress=progress)
        except RoverOptError as e:  # the re-run stands; the profile is not shown drivable
            bad.append(f"forward run failed: {e}")
        else:
            if not m.tracking["within_tolerance"]:
                bad.append(f"forward run: the speed loop does not follow the profile (largest "
                           f"error {m.tracking['max_speed_error_m_s'] * 1e3:.3g} mm/s > "
                           f"{TRACKING_TOL * 1e3:g} mm/s"
                           + ("" if m.tracking["reached_end"] else "; stopped short") + ")")
        m.violations += bad
        m.feasible = m.feasible and not bad
    return m, df, rt


def evaluate(model: RoverModel, theta: np.ndarray, speed: float, span: tuple[float, float],
             n_points: int, limits: Any, progress: bool = False,
             control: dict | None = None, **kw: Any):
    """:func:`~rover_opt.design.verify.evaluate_design`, and on a soft terrain §18.2's
    controller at the same states (:func:`~rover_opt.design.study.soil.rerun_on_soil`, with
    ``control``: what it chooses the forces for): the energy and peak torque are then the
    soil's, and a state without forces a violation."""
    soft = model.terrain.soil is not None
    if soft:
        kw["friction_needed"] = False
    m, df, rt = evaluate_design(model, theta, speed, span, n_points,
                                rigid_limits(limits, soft), progress=progress, **kw)
    if soft:
        apply_soil(m, rerun_on_soil(model, theta, rt.xs, rt.C, speed, limits, progress,
                                    control))
    return m, df, rt


def classify(res: Any, verified: bool) -> str:
    """'optimal' only for Solve_Succeeded (``res``: a design or course result) confirmed by the
    re-run (``verified``: every limit met on the fine grid)."""
    if res.success and verified:
        return "optimal"
    if res.success:
        return "optimal_at_nodes_violated_between"
    if res.status == "Infeasible_Problem_Detected":
        return "infeasible"
    return "not_converged"


class IpoptProgress:
    """A progress bar of Ipopt's iterations (objective and constraint violation shown)."""

    def __init__(self, max_iter: int, label: str, enabled: bool):
        self.bar = Progress(max_iter, label, enabled=enabled, unit="iter")

    def __call__(self, it: int, f: float, viol: float) -> None:
        self.bar.note(f"objective {f:.5g}, violation {viol:.1e}")
        self.bar(it + 1)

    def close(self) -> None:
        self.bar.close()


def run_study(path: str | Path, out: str | Path | None = None, force: bool = False,
              quick: bool = False, progress: bool = True) -> StudyResult:
    """Load, solve, verify and write a study.

    Parameters
    ----------
    path : str or Path
        The study file.
    out : str or Path, optional
        The run folder (default ``runs/<study name>``).
    force : bool
        Replace an existing run folder (it is refused otherwise, before any work).
    quick : bool
        The study's ``quick`` settings (coarser, for CI).
    progress : bool
        Progress bars on stderr; messages go to the ``rover_opt`` logger either way.

    Returns
    -------
    StudyResult
        ``status`` is 'optimal' only when Ipopt reports Solve_Succeeded and the simulator's
        re-run on the fine grid finds every limit met.

    Raises
    ------
    ConfigError, RunFolderExists
        Bad input, or a run folder that may not be replaced; nothing is computed.
    KeyboardInterrupt
        Ctrl-C: stops within an Ipopt iteration; no folder is written.
    """
    study, rover, terrain = load_study(path, quick)
    final = Path(out) if out is not None else Path("runs") / study.name
    owner = RunOwner("study", study.name, study_fingerprint(study, rover, terrain))
    # Staged from the start: a folder that may not (or cannot) be written is refused before
    # the work, and an interrupted run leaves nothing behind.
    with staged_folder(final, owner, force) as tmp:
        result = _solve_and_verify(study, rover, terrain, progress)
        write_study_folder(tmp, study, rover, result)
    result.folder = final
    log.info("[%s] %s; wrote %s/", study.name, result.status, final)
    return result


def _solve(tag: str, problem: Any, study: Study, progress: bool) -> Any:
    """Ipopt on a study's NLP (one route or a course) with its progress bar, logged."""
    bar = IpoptProgress(study.max_iter, "Ipopt", progress)
    try:
        res = problem.solve(study.weights, tol=study.tol, max_iter=study.max_iter, monitor=bar)
    finally:
        bar.close()
    log.info("%s Ipopt: %s after %d iterations, %.1f s", tag, res.status,
             res.stats["iterations"], res.stats["solve_seconds"])
    return res


def _solve_and_verify(study: Study, rover: RoverDescription, terrain: Terrain,
                      progress: bool) -> StudyResult:
    """Build and solve the NLP, re-run both designs through the simulator, and summarize."""
    if study.scenarios:
        return _solve_and_verify_course(study, rover, progress)
    tag = f"[{study.name}]"
    t0 = time.perf_counter()
    log.info("%s building the NLP: %d design variables, %d nodes", tag,
             sum(v.free for v in study.variables), study.nodes)
    prep = prepare(study, rover, terrain)
    model, th0, span, problem = prep.model, prep.theta0, prep.span, prep.problem
    log.info("%s solving with Ipopt: %d variables, %d constraints (built in %.1f s)", tag,
             problem.n_variables, problem.rows.size, problem.build_seconds)
    res = _solve(tag, problem, study, progress)
    n_fine = study.nodes * study.verify_factor
    log.info("%s verifying both designs with the simulator on %d states", tag, n_fine)
    m_init, df_init, rt_init = evaluate(model, th0, problem.speed, span, n_fine,
                                        study.limits, checks=problem.checks,
                                        c0=problem.warm.C[0], progress=progress,
                                        control=soil_control(study.weights))
    m_opt, df_opt, rt_opt = verify(prep, res, progress)
    if problem.stress_sections is not None and any(
            "stress at" in v for v in m_opt.violations):
        # The NLP carried stress rows only for the sections near their limit at the start;
        # the re-run found another one over it: once more with every section.
        log.info("%s a section without stress rows is overloaded: solving again with all",
                 tag)
        prep = prepare(study, rover, terrain, stress="all")
        problem = prep.problem
        res = _solve(tag, problem, study, progress)
        m_opt, df_opt, rt_opt = verify(prep, res, progress)
    status = classify(res, m_opt.feasible)
    runs = StudyRuns(model, th0, (rt_init, df_init), (rt_opt, df_opt))
    speed_profile = None if study.profile is None else \
        _free_speed_summary(prep, res, m_opt, df_opt, runs, progress)
    summary = StudySummary(
        **_solve_fields(study, res, status, n_fine, t0),
        path=path_summary(model),
        initial=m_init.as_dict(),
        optimized=m_opt.as_dict(),
        nlp_objectives_at_nodes=res.objectives,
        design={v.name: res.design[v.name] for v in study.variables},
        design_sensitivity=sensitivity_table(study, res),
        binding_constraints=res.binding,
        verification_violations=m_opt.violations[:50],
        initial_violations=m_init.violations[:20],
        traversal_time_s=m_opt.traversal_time_s,
        speed_profile=speed_profile)
    return StudyResult(status, status == "optimal", res, m_init, m_opt, summary, runs=runs)


def _solve_fields(study: Study, res: Any, status: str, n_fine: int, t0: float) -> dict:
    """The summary's fields every study has, one terrain or a course: the status, the solve's
    outcome, timings (s) and size, and the grids."""
    return dict(study=study.name, status=status, solver_status=res.status, objective=res.cost,
                objective_weights=study.weights, solve_seconds=res.stats["solve_seconds"],
                build_seconds=res.stats["build_seconds"],
                wall_seconds=time.perf_counter() - t0, iterations=res.stats["iterations"],
                n_variables=res.stats["n_variables"], n_constraints=res.stats["n_constraints"],
                compiled_callbacks=res.stats.get("compiled_callbacks"), nodes=study.nodes,
                verification_states=n_fine)


def _free_speed_summary(prep: Prepared, res: DesignResult, m_opt: Metrics,
                        df_opt: pd.DataFrame | None, runs: StudyRuns, progress: bool) -> dict:
    """A free profile's extras: the optimized design at the constant speed of the same
    traversal time (the baseline the profile must beat), and a forward run in which the
    rover's speed loop tracks the profile (fed forward with the re-run's QP torques), as the
    re-run measured it."""

    st, model = prep.study, prep.model
    out: dict[str, Any] = {"settings": st.profile.resolved(),
                           "nlp_traversal_time_s": res.objectives["traversal_time"],
                           "target_time_s": prep.problem.target_time}
    if df_opt is None:
        return out
    T = m_opt.traversal_time_s
    if prep.problem.target_time is not None:
        # The NLP integrates the time at its nodes, the re-run on the fine grid.
        out["time_error_pct"] = 100 * (T / prep.problem.target_time - 1)
    rt = runs.optimized[0]
    length = float(rt.sigma[-1] - rt.sigma[0])
    u_c = length / T
    log.info("[%s] the optimized design at the constant speed of the same time (%.4g m/s)",
             st.name, u_c)
    m_c, df_c, _ = evaluate_design(model, res.theta, u_c, prep.span, len(df_opt), st.limits,
                                   checks=prep.problem.checks, route=rt, progress=progress)
    out["constant_speed_m_s"] = u_c
    out["constant_speed_same_time"] = {k: getattr(m_c, k) for k in METRIC_NAMES}
    out["constant_speed_violations"] = m_c.violations[:20]
    out["speed_min_m_s"], out["speed_max_m_s"] = float(df_opt["u"].min()), float(df_opt["u"].max())
    out["accel_max_m_s2"] = float(np.abs(df_opt["udot"]).max())
    runs.baseline = (u_c, df_c)
    if m_opt.tracking is not None:
        out["tracking"] = {k: v for k, v in m_opt.tracking.items() if k != "series"}
        runs.forward = m_opt.tracking["series"]
    return out


def _solve_and_verify_course(study: Study, rover: RoverDescription,
                             progress: bool) -> StudyResult:
    """A course: every scenario's NLP in one (:class:`~rover_opt.design.nlp.course.CourseProblem`)
    with one design, then each route's re-run of both designs."""
    tag = f"[{study.name}]"
    t0 = time.perf_counter()
    log.info("%s building the course NLP: %d scenarios, %d design variables, %d nodes each",
             tag, len(study.scenarios), sum(v.free for v in study.variables), study.nodes)
    preps: dict[str, Prepared] = {}
    for sc in study.scenarios:
        st = dataclasses.replace(study, limits=sc.limits(study.limits),
                                 terrain_path=sc.terrain_path, scenarios=())
        preps[sc.name] = prepare(st, sc.rover(rover), sc.terrain)
    course = CourseProblem({k: p.problem for k, p in preps.items()},
                           {sc.name: sc.weight for sc in study.scenarios}, study.aggregate,
                           study.alpha)
    log.info("%s solving with Ipopt: %d variables, %d constraints", tag, course.n_variables,
             course.n_g)
    res = _solve(tag, course, study, progress)
    n_fine = study.nodes * study.verify_factor
    per: dict[str, dict] = {}
    runs: dict[str, StudyRuns] = {}
    viol: list[str] = []
    feasible = True
    for sc in study.scenarios:
        prep, r = preps[sc.name], res.results[sc.name]
        log.info("%s verifying both designs on %s (%d states)", tag, sc.name, n_fine)
        m_init, df_init, rt_init = evaluate(
            prep.model, prep.theta0, study.speed, prep.span, n_fine, prep.study.limits,
            checks=prep.problem.checks, c0=prep.problem.warm.C[0], progress=progress,
            control=soil_control(study.weights))
        m_opt, df_opt, rt_opt = verify(prep, r, progress)
        feasible &= m_opt.feasible
        viol += [f"{sc.name}: {v}" for v in m_opt.violations[:20]]
        per[sc.name] = {"weight": sc.weight, "overrides": {**sc.parameters, **sc.ground},
                        "terrain": str(sc.terrain_path), "path": path_summary(prep.model),
                        "initial": m_init.as_dict(), "optimized": m_opt.as_dict(),
                        "nlp_objectives_at_nodes": r.objectives,
                        "verification_violations": m_opt.violations[:20]}
        runs[sc.name] = StudyRuns(prep.model, prep.theta0, (rt_init, df_init), (rt_opt, df_opt),
                                  r.theta)
    status = classify(res, feasible)
    first = res.results[study.scenarios[0].name]
    ensemble: dict = {}
    if study.ground_class is not None:
        # The design on ground it was not optimized on: optimal only if fresh profiles keep
        # every constraint with the study's chance (its 95 % lower bound).
        log.info("%s the design on %d fresh profiles of %s", tag,
                 len(study.ground_class.fresh), study.ground_class.label)
        st1 = dataclasses.replace(study, scenarios=(),
                                  terrain_path=study.ground_class.base_path)

        def rerun(terrain: Terrain) -> Metrics:
            model, _, span = study_route(st1, rover, terrain)
            return evaluate(model, first.theta, study.speed, span, n_fine, study.limits)[0]

        oos = out_of_sample(study.ground_class, rerun, progress)
        ensemble = {"training_seeds": list(study.ground_class.seeds), "out_of_sample": oos,
                    "in_sample": in_sample(per)}
        if status == "optimal" and not oos["certified"]:
            status = "optimal_in_sample"
            viol.append(f"fresh ground: {oos['feasible']} of {oos['profiles']} profiles keep "
                        f"every constraint; the 95 % lower bound {oos['chance_lower_bound']:.3f}"
                        f" is below the chance {oos['chance']:g}")
    over = worst_over if study.ground_class is None else mean_over
    summary = StudySummary(
        **_solve_fields(study, res, status, n_fine, t0),
        aggregate=study.aggregate if study.alpha is None else f"cvar {study.alpha:g}",
        scenario_objectives=res.scenario_costs, **ensemble,
        # The course's figure of merit per metric: the worst scenario (a ground class's: the
        # mean over its training profiles).
        initial=over({k: v["initial"] for k, v in per.items()}),
        optimized=over({k: v["optimized"] for k, v in per.items()}),
        per_terrain=per,
        design={v.name: res.design[v.name] for v in study.variables},
        design_sensitivity=None,
        binding_constraints=[f"{k}: {b}" for k, r in res.results.items() for b in r.binding],
        verification_violations=viol[:50])
    out = StudyResult(status, status == "optimal", first, None, None, summary,
                      runs=runs[study.scenarios[0].name])
    out.course = runs
    return out


def sensitivity_table(study: Study, res: DesignResult) -> dict:
    """The design sensitivities for summary.json: per free parameter ∂J/∂θ (in the
    objective's unit per unit of the parameter), the relative sensitivity (∂J/∂θ)·θ/J and
    whether the parameter sits at a bound (only there is the sensitivity nonzero)."""
    single = len([w for w in study.weights.values() if w > 0]) == 1
    obj = next(k for k, w in study.weights.items() if w > 0) if single else None
    J = res.objectives[obj] if single else res.cost
    unit = {"energy": "J", "peak_torque": "N·m", "cg_straightness": "m",
            "traversal_time": "s"}.get(obj, "1")
    out = {"objective": obj or "weighted sum (normalized)", "unit": f"{unit} per unit of the "
           "parameter", "parameters": {}}
    for v in study.variables:
        if not v.free:
            continue
        g = res.design_gradient.get(v.name, 0.0)
        val = res.design[v.name]
        side = v.bound_at(val)
        at = f"{side} bound" if side else "interior"
        out["parameters"][v.name] = {"d_objective": g, "relative": g * val / J if J else 0.0,
                                     "value": val, "at": at}
    return out
