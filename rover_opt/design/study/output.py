"""A study's run folder: study.yaml, design.yaml (the optimized rover, which loads back as a
config), metrics.csv, the per-state series, the figures, and summary.json last (its presence
means the folder is complete)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from rover_opt.design.study.result import StudyResult
from rover_opt.design.study.spec import Study
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.dynamics import RoverModel


def design_description(rover: RoverDescription, model: RoverModel, theta: np.ndarray,
                       c_flat: np.ndarray) -> dict:
    """The optimized rover as a YAML mapping that loads back as a config: new parameter
    values and rest-pose guesses taken from an assembled pose on flat ground."""
    out = rover.with_parameters(**dict(zip(rover.parameter_names, map(float, theta),
                                           strict=True))).to_dict()
    nw = model.nw
    ref = model.kin.ref
    x0 = rover.wheels[ref].x_guess
    out["angles"] = {a: float(c_flat[nw + i]) for i, a in enumerate(rover.angles)}
    for j, w in enumerate(out["wheels"]):
        w["x_guess"] = float(c_flat[j] - c_flat[ref] + x0)
    return out


def write_study_folder(folder: Path, study: Study, rover: RoverDescription,
                       result: StudyResult) -> None:
    """Everything a study writes: study.yaml, design.yaml, metrics.csv, series_*.csv, the
    figures and summary.json (last: its presence means the folder is complete)."""
    # plots load matplotlib: only when a run folder's figures are drawn
    from rover_opt.plots.report import sensitivity_figure, study_figures

    res, summary, runs = result.design, result.summary, result.runs
    model, th0 = runs.model, runs.theta0
    (rt_init, df_init), (rt_opt, df_opt) = runs.initial, runs.optimized
    (folder / "study.yaml").write_text(yaml.safe_dump(study.resolved(), sort_keys=False))
    if study.scenarios:
        _write_course(folder, study, rover, result)
        return
    if df_opt is not None:
        desc = design_description(rover, model, res.theta, rt_opt.C[0])
        header = (f"# Optimized by rover-opt study {study.source} ({summary.status}); loads "
                  "back as a rover config.\n")
        (folder / "design.yaml").write_text(header + yaml.safe_dump(desc, sort_keys=False))
    metrics = pd.DataFrame([{"design": "initial", **summary.initial},
                            {"design": "optimized", **summary.optimized}])
    metrics.to_csv(folder / "metrics.csv", index=False)
    df_init.to_csv(folder / "series_initial.csv", index=False)
    if df_opt is not None:
        df_opt.to_csv(folder / "series_optimized.csv", index=False)
        study_figures(model, (th0, rt_init.C, df_init), (res.theta, rt_opt.C, df_opt), folder,
                      study.name)
        if study.profile is not None:
            from rover_opt.plots.report import speed_profile_figure  # matplotlib

            if runs.baseline is not None:
                runs.baseline[1].to_csv(folder / "series_constant_speed.csv", index=False)
            if runs.forward is not None:
                runs.forward.to_csv(folder / "series_forward.csv", index=False)
            speed_profile_figure(model, res.theta, rt_opt.C, df_opt, runs.baseline, runs.forward,
                                 folder / "speed_profile.png",
                                 f"{study.name}: speed along the route "
                                 f"({summary.traversal_time_s:.2f} s)")
    sensitivity_figure(summary.design_sensitivity, folder / "sensitivity.png",
                       f"{study.name}: design sensitivities at the optimum")
    (folder / "summary.json").write_text(summary.to_json())


def _write_course(folder: Path, study: Study, rover: RoverDescription,
                  result: StudyResult) -> None:
    """A course's files: design.yaml (the base rover with the shared design), metrics.csv (a
    row per scenario and design, and the course's worst), and per scenario its series and
    figures in terrains/<name>/; summary.json last."""
    from rover_opt.plots.report import study_figures  # matplotlib, as above

    summary, course = result.summary, result.course
    design = summary.design
    first = course[study.scenarios[0].name]
    rt_opt = first.optimized[0]
    if rt_opt is not None:
        th = np.array([{**rover.parameters, **design}[n] for n in rover.parameter_names], float)
        desc = design_description(rover, first.model, th, rt_opt.C[0])
        header = (f"# Optimized by rover-opt study {study.source} ({summary.status}) over "
                  f"{len(study.scenarios)} terrains; loads back as a rover config.\n")
        (folder / "design.yaml").write_text(header + yaml.safe_dump(desc, sort_keys=False))
    rows = []
    for name, v in summary.per_terrain.items():
        for d in ("initial", "optimized"):
            rows.append({"terrain": name, "design": d, **v[d]})
    for d in ("initial", "optimized"):
        rows.append({"terrain": "worst", "design": d, **getattr(summary, d)})
    pd.DataFrame(rows).to_csv(folder / "metrics.csv", index=False)
    for name, runs in course.items():
        sub = folder / "terrains" / name
        sub.mkdir(parents=True)
        (rt_i, df_i), (rt_o, df_o) = runs.initial, runs.optimized
        df_i.to_csv(sub / "series_initial.csv", index=False)
        if df_o is not None:
            df_o.to_csv(sub / "series_optimized.csv", index=False)
            study_figures(runs.model, (runs.theta0, rt_i.C, df_i), (runs.theta, rt_o.C, df_o), sub,
                          f"{study.name} on {name}")
    if summary.out_of_sample is not None:
        from rover_opt.plots.ensemble import ensemble_figure  # matplotlib, as above

        ensemble_figure(summary.per_terrain, summary.in_sample, summary.out_of_sample,
                        folder / "ensemble.png", study.name)
    (folder / "summary.json").write_text(summary.to_json())
