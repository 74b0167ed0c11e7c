"""A study's course: several terrains, each with its weight and the conditions that differ
there (a heavier payload, a slipperier ground), designed for at once (docs/model.md §11).

A study names ``terrains:`` instead of ``terrain:``::

    terrains:
      - {file: ../configs/bump.yaml, weight: 1}
      - {file: ../configs/step.yaml, weight: 1, name: step_loaded,
         overrides: {m_body: 26, mu: 0.45}}
    aggregate: worst        # or sum (default)

``overrides`` may set any rover parameter the design does not free, and the ground's ``mu``
and ``N_min``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rover_opt.core.config import brief, keys, label, mapping, number, sequence
from rover_opt.core.errors import AssemblyError, ConfigError
from rover_opt.design.limits import Limits
from rover_opt.design.nlp import DesignVariable
from rover_opt.ground.terrain import Terrain
from rover_opt.ground.terrain_file import load_terrain
from rover_opt.rover.description import MAX_MAGNITUDE, RoverDescription
from rover_opt.rover.parameter_values import check_normal_floor, check_parameter_values

MAX_SCENARIOS = 10
GROUND_KEYS = {"mu": (0.0, 10.0), "N_min": (0.0, 1e5)}


@dataclass(frozen=True)
class Scenario:
    """One route of a course: its terrain, weight and overrides (rover parameters; ground
    ``mu`` and ``N_min``)."""

    name: str
    terrain_path: Path
    weight: float
    parameters: dict[str, float] = field(default_factory=dict)
    ground: dict[str, float] = field(default_factory=dict)
    terrain: Terrain = field(default=None, compare=False, repr=False)

    def rover(self, rover: RoverDescription) -> RoverDescription:
        """The rover of this scenario (overridden parameters and ground)."""
        r = rover.with_parameters(**self.parameters) if self.parameters else rover
        if self.ground:
            r = dataclasses.replace(r, ground=dataclasses.replace(r.ground, **self.ground))
        return r

    def limits(self, limits: Limits) -> Limits:
        """The study's limits with this scenario's ground."""
        return dataclasses.replace(limits, **self.ground) if self.ground else limits

    def assemble(self, kin: Any, x_start: float, theta: Any, src: str, i: int) -> None:
        """Assemble this scenario's rover (``kin``, its Kinematics) at the route start
        ``x_start`` (m) when it overrides parameters: the error names the study and the
        override (a scenario without overrides is assembled by whoever builds the model)."""
        if not self.parameters:
            return
        try:
            kin.assemble(x_start, theta)
        except AssemblyError as e:
            raise AssemblyError(e.loop, e.x_ref, e.detail + f"; scenario {self.name!r} with "
                                f"terrains[{i}].overrides", source=src,
                                ref_name=e.ref_name) from None

    def resolved(self) -> dict[str, Any]:
        return {"name": self.name, "file": str(self.terrain_path), "weight": self.weight,
                "overrides": {**self.parameters, **self.ground}}


def check_floor(src: str, d: dict, rover: RoverDescription, sc: Any, i: int, limits: Limits,
                 values: dict[str, float]) -> None:
    """The least normal force a scenario asks (its override, else the study's or the rover's)
    must be one its rover's weight can give every wheel (``check_normal_floor``)."""
    if sc is not None and "N_min" in sc.ground:
        n_min, key = sc.ground["N_min"], f"terrains[{i}].overrides.N_min"
    elif "normal_force" in (d.get("constraints") or {}):
        n_min, key = limits.N_min, "constraints.normal_force.min"
    else:
        return  # the rover's own, checked with its file
    check_normal_floor(rover, n_min, values, src, key)


def parse_scenarios(src: str, raw: Any, base: Path, rover: RoverDescription,
                    variables: list[DesignVariable], resolve: Any) -> tuple[Scenario, ...]:
    """The ``terrains`` list of a study.

    Parameters
    ----------
    src : str
        The study file (named in errors).
    raw : list
        The YAML value.
    base : Path
        The study's folder (terrain files are relative to it).
    resolve : callable
        ``resolve(key, value) -> Path``: the study's own file-key check.

    Raises
    ------
    ConfigError
        Naming ``terrains[i].<key>``.
    """
    items = sequence(src, "terrains", raw, MAX_SCENARIOS)
    if not items:
        raise ConfigError(src, "terrains", "must list at least one {file: T.yaml, weight: w}")
    listed = {v.name for v in variables}
    initial = dict(rover.parameters)
    initial.update({v.name: v.initial for v in variables})
    out: list[Scenario] = []
    for i, item in enumerate(items):
        key = f"terrains[{i}]"
        item = mapping(src, key, item)
        keys(src, key, item, {"file", "weight", "overrides", "name"}, ("file",))
        path = resolve(f"{key}.file", item["file"])
        w = number(src, f"{key}.weight", item.get("weight", 1.0), nonneg=True, hi=1e6)
        params: dict[str, float] = {}
        ground: dict[str, float] = {}
        ov = mapping(src, f"{key}.overrides", item.get("overrides", {}) or {})
        for k, v in ov.items():
            kk = f"{key}.overrides.{str(k)[:40]}"
            if k in GROUND_KEYS:
                lo, hi = GROUND_KEYS[k]
                ground[k] = number(src, kk, v, positive=k == "mu", nonneg=k != "mu",
                                   lo=None if k == "mu" else lo, hi=hi)
            elif k in rover.parameters:
                if k in listed:
                    raise ConfigError(src, kk, f"{k} is in the design (its value is the design's "
                                      "in every scenario); drop it from the design to override "
                                      "it per scenario")
                params[k] = number(src, kk, v, lo=-MAX_MAGNITUDE, hi=MAX_MAGNITUDE)
            else:
                raise ConfigError(src, kk, f"{brief(k)} is neither a parameter of rover "
                                  f"'{rover.name}' nor a ground value (mu, N_min)")
        if params:
            check_parameter_values(rover, {**initial, **params}, src,
                                   param_key=lambda n, kk=key: f"{kk}.overrides.{n}",
                                   expr_key=lambda e, kk=key: f"{kk}.overrides")
        # In wheel radii: the radius this scenario overrides, else the rover file's (as a
        # study's one terrain; docs/model.md §2).
        terrain = load_terrain(path, params.get(rover.wheel_radius,
                                                rover.parameters[rover.wheel_radius]))
        name = label(src, f"{key}.name", item.get("name", terrain.name))
        if any(s.name == name for s in out):
            raise ConfigError(src, f"{key}.name", f"{name!r} names two scenarios; give each a "
                              "name (the terrain's name is the default)")
        out.append(Scenario(name, path, w, params, ground, terrain))
    if not any(s.weight > 0 for s in out):
        raise ConfigError(src, "terrains", "needs at least one positive weight")
    return tuple(out)


def worst_over(per: dict[str, dict[str, float]]) -> dict[str, float]:
    """Per metric, the worst value over scenarios: the largest energy, torque, CG deviation,
    friction use and friction needed; the smallest margins and clearance."""
    lowest = {"min_normal_margin_N", "min_clearance_m", "min_drawbar_margin"}
    # In the first scenario's order, then what others add (a soft terrain's soil metrics).
    names = list(dict.fromkeys(k for v in per.values() for k in v))
    out = {}
    for k in names:
        vals = [v[k] for v in per.values()
                if k in v and not (isinstance(v[k], float) and math.isnan(v[k]))]
        out[k] = (min(vals) if k in lowest else max(vals)) if vals else math.nan
    return out


__all__ = ["GROUND_KEYS", "MAX_SCENARIOS", "Scenario", "check_floor", "parse_scenarios",
           "worst_over"]
