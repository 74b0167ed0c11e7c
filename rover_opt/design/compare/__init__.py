"""Comparisons: designs optimized for different objectives, or rovers of different
topologies each at its own optimum, scored on every metric. :mod:`.spec` reads a compare file
(:func:`load_compare`), :mod:`.run` runs it (:func:`run_compare`)."""

from rover_opt.design.compare.run import CompareResult, run_compare
from rover_opt.design.compare.spec import (
    ClimbSettings,
    CompareSpec,
    Normalization,
    load_compare,
    normalize_rover,
    total_mass,
)

__all__ = ["ClimbSettings", "CompareResult", "CompareSpec", "Normalization", "load_compare",
           "normalize_rover", "run_compare", "total_mass"]
