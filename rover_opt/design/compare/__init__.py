"""Comparisons: designs optimized for different objectives, or rovers of different
topologies each at its own optimum, scored on every metric. :mod:`.spec` reads a compare file
(:func:`load_compare`), :mod:`.normalize` brings its rovers to one mass, radius and motor
strength, :mod:`.run` runs it (:func:`run_compare`)."""

from rover_opt.design.compare.normalize import (
    Normalization,
    normalize_motors,
    normalize_rover,
    stall_pull_per_weight,
    total_mass,
)
from rover_opt.design.compare.run import CompareResult, run_compare
from rover_opt.design.compare.spec import (
    ClimbSettings,
    CompareSpec,
    load_compare,
)

__all__ = ["ClimbSettings", "CompareResult", "CompareSpec", "Normalization", "load_compare",
           "normalize_motors", "normalize_rover", "run_compare", "stall_pull_per_weight",
           "total_mass"]
