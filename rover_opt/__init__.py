"""rover_opt: rover suspension design by optimization on exact Kane dynamics."""

from .dynamics import RoverModel
from .errors import AssemblyError, ConfigError, RoverOptError
from .mechanism import RoverDescription, load_rover, rover_from_dict
from .terrain import Bump, Terrain, load_terrain, terrain_from_dict

__all__ = ["AssemblyError", "Bump", "ConfigError", "RoverDescription", "RoverModel",
           "RoverOptError", "Terrain", "load_rover", "load_terrain", "rover_from_dict",
           "terrain_from_dict"]
__version__ = "0.1.0"
