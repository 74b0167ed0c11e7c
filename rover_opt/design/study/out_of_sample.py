"""A ground-class design on ground it was not optimized on (docs/model.md §20.2): the
optimized design re-run on fresh seeded profiles of the class, every metric's sample mean,
spread and 95 % confidence interval, and the chance that a fresh profile keeps every
constraint with its exact lower confidence bound."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from rover_opt.core.compiled import cache_only
from rover_opt.core.errors import RoverOptError
from rover_opt.core.util import Progress, raise_if_interrupted
from rover_opt.design.ensemble import CONFIDENCE, clopper_pearson_lower
from rover_opt.ground.terrain import Terrain

log = logging.getLogger("rover_opt")

#: Two-sided 97.5 % quantiles of Student's t for 1–30 degrees of freedom.
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t975(df: int) -> float:
    """Student's t 97.5 % quantile (a 95 % two-sided interval) for ``df`` ≥ 1 degrees of
    freedom: the table to 30, the Cornish–Fisher expansion beyond (error below 1e-4)."""
    if df <= len(_T975):
        return _T975[df - 1]
    z = 1.959964
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def sample_stats(values: list[float]) -> dict[str, Any]:
    """Mean, standard deviation (n − 1) and the 95 % t interval of the mean of the finite
    ``values`` (NaN are left out and counted)."""
    v = np.array([x for x in values if isinstance(x, (int, float)) and math.isfinite(x)])
    out: dict[str, Any] = {"n": int(len(v)), "not_finite": len(values) - int(len(v))}
    if len(v) == 0:
        return {**out, "mean": math.nan, "std": math.nan, "ci95": [math.nan, math.nan]}
    mean = float(v.mean())
    std = float(v.std(ddof=1)) if len(v) > 1 else math.nan
    half = t975(len(v) - 1) * std / math.sqrt(len(v)) if len(v) > 1 else math.nan
    return {**out, "mean": mean, "std": std, "ci95": [mean - half, mean + half],
            "min": float(v.min()), "max": float(v.max())}


def out_of_sample(ground_class: Any, rerun: Callable[[Terrain], Any],
                  progress: bool = False) -> dict[str, Any]:
    """A design re-run on every fresh seed of ``ground_class``.

    Parameters
    ----------
    ground_class : GroundClass
    rerun : callable
        ``rerun(terrain) -> Metrics``: the design's re-run on one profile (the study's
        verification on its fine grid); a RoverOptError is a profile it cannot cross.

    Returns
    -------
    dict
        ``seeds``; ``metrics``: per metric :func:`sample_stats`; ``per_seed``: each seed's
        metrics and violations; ``feasible``: how many seeds keep every constraint;
        ``chance``: the study's level, ``chance_lower_bound``: the exact (Clopper–Pearson)
        95 % lower bound on the probability that a fresh profile keeps every constraint, and
        ``certified``: whether it reaches the level.
    """
    gc = ground_class
    per: dict[str, dict] = {}
    bar = Progress(len(gc.fresh), "fresh ground", enabled=progress)
    try:
        for seed in gc.fresh:
            raise_if_interrupted()
            try:
                # One route each: their kernels would not pay for a compile.
                with cache_only():
                    m = rerun(gc.terrain(seed))
                per[str(seed)] = {"metrics": m.as_dict(), "feasible": bool(m.feasible),
                                  "violations": m.violations[:5]}
            except RoverOptError as e:  # a profile the design cannot cross: a failure
                per[str(seed)] = {"metrics": {}, "feasible": False,
                                  "violations": [f"re-run failed: {e}"]}
            bar(1)
    finally:
        bar.close()
    names = list(dict.fromkeys(k for v in per.values() for k in v["metrics"]))
    metrics = {k: sample_stats([v["metrics"].get(k, math.nan) for v in per.values()])
               for k in names}
    k_ok = sum(v["feasible"] for v in per.values())
    lower = clopper_pearson_lower(k_ok, len(per))
    return {"seeds": list(gc.fresh), "metrics": metrics, "feasible": k_ok,
            "profiles": len(per), "chance": gc.chance, "confidence": CONFIDENCE,
            "chance_lower_bound": lower, "certified": lower >= gc.chance, "per_seed": per}


def in_sample(per_terrain: dict[str, dict]) -> dict[str, dict]:
    """Per metric, :func:`sample_stats` of the optimized design over the training profiles."""
    names = list(dict.fromkeys(k for v in per_terrain.values() for k in v["optimized"]))
    return {k: sample_stats([v["optimized"].get(k, math.nan) for v in per_terrain.values()])
            for k in names}


__all__ = ["in_sample", "out_of_sample", "sample_stats", "t975"]
