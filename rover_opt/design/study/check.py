"""Checking files without solving anything: a study (its rover, terrain and route, the
initial design assembled), a rover on a terrain, a terrain with a rover, and telling the kinds
of file apart (:func:`file_kind`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rover_opt.core.config import mapping, read_yaml
from rover_opt.core.errors import AssemblyError, ConfigError
from rover_opt.design.study.pipeline import study_route
from rover_opt.design.study.spec import load_study
from rover_opt.ground.terrain_file import load_terrain
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.rover_file import load_rover


def check_study(path: str | Path, quick: bool = False) -> dict:
    """Check a study file without building its NLP.

    Loads and validates the study, its rover and terrain (:func:`load_study`), builds the
    model, derives the route as :func:`prepare` does (the default route widened by
    ``route_margin``), checks it (length, followability) and assembles the initial design at
    its start.

    Returns
    -------
    dict
        ``name``, ``rover``, ``terrain``, ``free`` (number of free design variables), ``nodes``
        and ``route`` ((start, end), m).

    Raises
    ------
    ConfigError
        For any bad input (naming the file at fault).
    AssemblyError
        If the initial design cannot be assembled at the route start; it names the study when
        the study changes initial values, else the rover file.
    """
    study, rover, terrain = load_study(path, quick)
    model, th0, span = study_route(study, rover, terrain)
    try:
        model.kin.assemble(span[0], th0)
    except AssemblyError as e:
        if any(v.initial != rover.parameters[v.name] for v in study.variables):
            raise AssemblyError(e.loop, e.x_ref, e.detail + "; the study's initial design",
                                source=study.source, ref_name=e.ref_name) from None
        raise
    return {"name": study.name, "rover": rover.name, "terrain": terrain.name,
            "free": sum(v.free for v in study.variables), "nodes": study.nodes,
            "route": (float(span[0]), float(span[1]))}


def check_rover(path: str | Path, terrain_path: str | Path | None = None) -> dict:
    """Check a rover file on a terrain (default: the package's reference bump).

    Loads both, builds the model, checks the default route (length, followability) and
    assembles the rover at the route start, where wheels that share a track must not overlap.

    Returns
    -------
    dict
        ``name``, ``wheels``, ``parameters`` (counts), ``terrain`` and ``route`` ((start, end),
        m).

    Raises
    ------
    ConfigError, AssemblyError
        Naming the file at fault.
    """
    model = RoverModel.from_files(path, terrain_path)
    rover, route = model.rover, model.kin.route(model.theta0)
    c0 = model.kin.assemble(route[0], model.theta0)
    _same_track_apart(model, c0, str(path))
    if rover.wheel_width is not None:  # what soft soil will ask of the rim, checked now
        from rover_opt.rover.soil_traction import soil_wheel

        soil_wheel(model)
    return {"name": rover.name, "wheels": rover.n_wheels, "parameters": len(rover.parameters),
            "terrain": model.terrain.name, "route": (float(route[0]), float(route[1]))}


def _same_track_apart(model: RoverModel, c: np.ndarray, src: str) -> None:
    """Refuse wheels that share a track (``checks.same_track``) and overlap at the state
    ``c``: their centres closer than two radii."""
    R = model.rover
    P = model.kin.positions(c, model.theta0)
    r = model.param(R.wheel_radius)
    centre = {w.name: w.centre for w in R.wheels}
    for i, (a, b) in enumerate(R.checks.same_track):
        d = float(np.linalg.norm(P[centre[a]] - P[centre[b]]))
        if d < 2 * r - 1e-9:
            raise ConfigError(src, f"checks.same_track[{i}]", f"wheels {a} and {b} share a "
                              f"track and overlap at rest: their centres are {d:.4g} m apart, "
                              f"less than two radii ({2 * r:.4g} m); the parameters place "
                              "them")


def check_terrain(path: str | Path, rover_path: str | Path) -> dict:
    """Check a terrain file with a rover: :func:`check_rover` on it, plus ``features`` (the
    number of features) in the result."""
    info = check_rover(rover_path, path)
    rover = load_rover(rover_path)
    return {"name": info["terrain"], "rover": info["name"], "route": info["route"],
            "features": len(load_terrain(path, rover.parameters[rover.wheel_radius]).features)}


#: The kinds of file :func:`file_kind` tells apart, each by keys only it has (so that a file
#: missing one, e.g. a study without objective, still gets its own loader's "missing" message).
KIND_KEYS = (("compare", {"studies"}), ("study", {"objective", "design", "rover"}),
             ("rover", {"wheels", "parameters", "points", "bodies"}),
             ("terrain", {"features", "route", "profile", "smoothing"}))


def file_kind(path: str | Path) -> str:
    """What a YAML file is: 'compare', 'study', 'rover' or 'terrain', by its top-level keys.

    Raises
    ------
    ConfigError
        If the file cannot be read as a mapping, or has none of the keys of any kind.
    """
    d = mapping(str(path), "<top>", read_yaml(path))
    for kind, marks in KIND_KEYS:
        if marks & set(d):
            return kind
    raise ConfigError(str(path), "<top>", "not a study (has objective), a rover (has wheels), "
                      "a terrain (has features or route) or a compare file (has studies)")
