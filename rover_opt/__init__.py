"""rover_opt: rover suspension design by optimization on exact Kane dynamics."""

import os

# CasADi's bundled OpenBLAS (under MUMPS, inside Ipopt) sums in a thread-count-dependent
# order, and some design NLPs then end at different points of a flat optimum on machines
# with different core counts, or in a sweep's workers and its parent. One thread makes every
# result reproducible and costs nothing at these problem sizes. Set before CasADi loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# What a user imports from Python; everything else is reached by its module
# (docs/model.md, "Architecture").
from rover_opt.core.errors import AssemblyError, ConfigError, RoverOptError  # noqa: E402
from rover_opt.core.version import __version__  # noqa: E402
from rover_opt.design.compare import CompareResult, run_compare  # noqa: E402
from rover_opt.design.nlp import DesignProblem, DesignResult  # noqa: E402
from rover_opt.design.study import (  # noqa: E402
    Study,
    StudyResult,
    StudySummary,
    load_study,
    run_study,
)
from rover_opt.design.sweep import SweepResult, run_pareto  # noqa: E402
from rover_opt.ground.terrain import Bump, Terrain  # noqa: E402
from rover_opt.ground.terrain_file import load_terrain, terrain_from_dict  # noqa: E402
from rover_opt.rover.description import RoverDescription  # noqa: E402
from rover_opt.rover.dynamics import RoverModel  # noqa: E402
from rover_opt.rover.rover_file import load_rover, rover_from_dict  # noqa: E402

__all__ = ["AssemblyError", "Bump", "CompareResult", "ConfigError", "DesignProblem",
           "DesignResult", "RoverDescription", "RoverModel", "RoverOptError", "Study",
           "StudyResult", "StudySummary", "SweepResult", "Terrain", "__version__",
           "load_rover", "load_study", "load_terrain", "rover_from_dict", "run_compare",
           "run_pareto", "run_study", "terrain_from_dict"]
