"""rover_opt: rover suspension design by optimization on exact Kane dynamics."""

import os

# CasADi's bundled OpenBLAS (under MUMPS, inside Ipopt) sums in a thread-count-dependent
# order, and some design NLPs then end at different points of a flat optimum on machines
# with different core counts, or in a sweep's workers and its parent. One thread makes every
# result reproducible and costs nothing at these problem sizes. Set before CasADi loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from rover_opt.core.errors import AssemblyError, ConfigError, RoverOptError  # noqa: E402
from rover_opt.core.version import __version__  # noqa: E402
from rover_opt.ground.terrain import Bump, Terrain, load_terrain, terrain_from_dict  # noqa: E402
from rover_opt.rover.description import RoverDescription, load_rover, rover_from_dict  # noqa: E402
from rover_opt.rover.dynamics import RoverModel  # noqa: E402

__all__ = ["AssemblyError", "Bump", "ConfigError", "RoverDescription", "RoverModel",
           "RoverOptError", "Terrain", "load_rover", "load_terrain", "rover_from_dict",
           "terrain_from_dict", "__version__"]
