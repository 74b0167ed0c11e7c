"""A ground-class design on ground it was not optimized on (docs/model.md §20.2): the
optimized design re-run on fresh seeded profiles of the class, every metric's sample mean,
spread and 95 % confidence interval, and the chance that a fresh profile keeps every
constraint with its exact lower confidence bound."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

from rover_opt.core.compiled import cache_only
from rover_opt.core.errors import ConfigError, RoverOptError
from rover_opt.core.util import Progress, raise_if_interrupted
from rover_opt.design.ensemble import CONFIDENCE, clopper_pearson_lower, sample_stats
from rover_opt.ground.terrain import Terrain

log = logging.getLogger("rover_opt")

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
            except ConfigError:
                raise  # an input the profile cannot be built from: the study's to fix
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


__all__ = ["in_sample", "out_of_sample"]
