"""A study's cost checks (docs/model.md §17): what the structure, spring-part and mass
constraints and objectives cannot mean for a rover, refused while the error can still name
the study's key."""

from __future__ import annotations

import casadi as ca

from rover_opt.core.errors import ConfigError
from rover_opt.design.limits import Limits
from rover_opt.design.nlp import DesignVariable
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.structure import total_mass_function


def check_costs(src: str, rover: RoverDescription, limits: Limits, weights: dict,
                 variables: list[DesignVariable], part_given: bool) -> None:
    """Refuse what §17's constraints and objectives cannot mean for this rover."""
    st = rover.structure
    if limits.safety_factor is not None and (
            st is None or all(st.sections[ln.section].shape is None for ln in st.links)):
        why = ("has no structure: block" if st is None else
               "has only mass-per-length sections (no tube to stress)")
        raise ConfigError(src, "constraints.structure", f"the rover {rover.name!r} {why}, so "
                          "there are no link stresses to bound (give its links tube sections "
                          "and a material, docs/model.md §17.1)")
    if part_given and limits.spring_part is not None and not any(
            sp.part.any for sp in rover.springs):
        raise ConfigError(src, "constraints.spring_part", f"no spring of the rover "
                          f"{rover.name!r} has a part: (springs[].part: max_extension, "
                          "max_compression, max_force)")
    if "mass" not in weights and limits.max_mass is None:
        return
    f = total_mass_function(rover)  # the mass as a function of the parameters
    th = ca.SX.sym("theta", len(rover.parameters))
    mass = f(th)
    names = list(rover.parameters)
    free = [v.name for v in variables if v.free]
    moves = [n for n in free if ca.depends_on(mass, th[names.index(n)])]
    theta0 = [rover.parameters[n] for n in names]
    for v in variables:
        theta0[names.index(v.name)] = v.initial
    m0 = float(f(theta0))
    if not moves:
        key = "objective.mass" if "mass" in weights else "constraints.mass.max"
        if "mass" in weights or m0 > limits.max_mass:
            raise ConfigError(src, key, f"the rover's mass ({m0:.4g} kg) depends on no free "
                              "parameter (no structure: whose lengths or sections are free, no "
                              "free mass)" + ("" if "mass" in weights else
                                              f", and it is above {limits.max_mass:g} kg"))


__all__ = ["check_costs"]
