"""rover_opt: rover suspension design by optimization on exact Kane dynamics."""

import importlib
import os

# CasADi's bundled OpenBLAS (under MUMPS, inside Ipopt) sums in a thread-count-dependent
# order, and some design NLPs then end at different points of a flat optimum on machines
# with different core counts, or in a sweep's workers and its parent. One thread makes every
# result reproducible and costs nothing at these problem sizes. Set before CasADi loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# What a user imports from Python; everything else is reached by its module
# (docs/model.md, "Architecture"). A rover, its ground and errors load at once; the design layer
# (the NLP, studies, sweeps, comparisons, and pandas with them) on first use, so that
# `import rover_opt` and the CLI start at CasADi's cost.
from rover_opt.core.errors import AssemblyError, ConfigError, RoverOptError  # noqa: E402
from rover_opt.core.version import __version__  # noqa: E402
from rover_opt.ground.terrain import Bump, Terrain  # noqa: E402
from rover_opt.ground.terrain_file import load_terrain, terrain_from_dict  # noqa: E402
from rover_opt.rover.description import RoverDescription  # noqa: E402
from rover_opt.rover.dynamics import RoverModel  # noqa: E402
from rover_opt.rover.rover_file import load_rover, rover_from_dict  # noqa: E402

_LAZY = {
    "CompareResult": "rover_opt.design.compare", "run_compare": "rover_opt.design.compare",
    "DesignProblem": "rover_opt.design.nlp", "DesignResult": "rover_opt.design.nlp",
    "Study": "rover_opt.design.study", "StudyResult": "rover_opt.design.study",
    "StudySummary": "rover_opt.design.study", "load_study": "rover_opt.design.study",
    "run_study": "rover_opt.design.study",
    "SweepResult": "rover_opt.design.sweep", "run_pareto": "rover_opt.design.sweep",
}


def __getattr__(name: str) -> object:
    """The design layer's names, imported on first use (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'rover_opt' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = ["AssemblyError", "Bump", "CompareResult", "ConfigError", "DesignProblem",
           "DesignResult", "RoverDescription", "RoverModel", "RoverOptError", "Study",
           "StudyResult", "StudySummary", "SweepResult", "Terrain", "__version__",
           "load_rover", "load_study", "load_terrain", "rover_from_dict", "run_compare",
           "run_pareto", "run_study", "terrain_from_dict"]
