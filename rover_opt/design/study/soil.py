"""A study on soft soil (docs/model.md §18.4): what it may ask for, and the soil its NLP
carries. A study whose terrain has a ``soil:`` designs on that soil: the energy takes the
soil's losses, the motors give the soil's torque, and ``sinkage``, ``slip`` and
``drawbar_margin`` become objectives."""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import TYPE_CHECKING

import numpy as np

from rover_opt.core.errors import ConfigError
from rover_opt.core.util import Progress
from rover_opt.design.nlp.soil_rows import SOIL_OBJECTIVES, SoilGround
from rover_opt.rover.dynamics import GRAVITY
from rover_opt.rover.soil_traction import LOAD_FLOOR_SHARE, soil_wheel

if TYPE_CHECKING:
    from rover_opt.design.limits import Limits
    from rover_opt.design.verify import Metrics
    from rover_opt.ground.terrain import Terrain
    from rover_opt.rover.description import RoverDescription
    from rover_opt.rover.dynamics import RoverModel

#: What the NLP on soil does not build (each takes the rigid wheel's torque τ_j, not the
#: soil's), and why a study asking for it is refused.
NOT_ON_SOIL = {"friction_required": "on soil the friction needed is the soil's: use slip or "
                                    "drawbar_margin",
               "battery_energy": "the battery's energy on soil is not built yet (it takes "
                                 "the rigid wheel's torques): use energy, which carries the "
                                 "soil's losses"}


def check_soil_study(src: str, rover: RoverDescription, terrain: Terrain, terrain_path: str,
                     weights: dict[str, float], limits: Limits, soil_elsewhere: bool = False,
                     free_speed: bool = False) -> None:
    """Refuse what a design on ``terrain`` cannot mean (see the module). In a course
    (``soil_elsewhere``: another of its terrains is soft) a rigid terrain may share a soil
    objective: it applies to the soft terrains only.

    Raises
    ------
    ConfigError
        Naming the study file (or the terrain's) and the key.
    """
    asked = [k for k in SOIL_OBJECTIVES if k in weights]
    if terrain.soil is None:
        if terrain.soil_patches:
            raise ConfigError(terrain_path, "soil_patches", "a design on soil needs one soil "
                              "under the whole route (soil:); patches are for traverse")
        if asked and not soil_elsewhere:
            raise ConfigError(src, f"objective.{asked[0]}", "is a soft-soil objective: the "
                              f"terrain {terrain.name!r} is rigid (give it a soil:)")
        return
    if terrain.soil_patches:
        raise ConfigError(terrain_path, "soil_patches", "a design on soil needs one soil "
                          "under the whole route; patches are for traverse")
    if free_speed:
        raise ConfigError(src, "speed.profile", "a free speed profile on soil is not built yet "
                          "(the re-run on soil is at constant speed)")
    for k, why in NOT_ON_SOIL.items():
        if k in weights:
            raise ConfigError(src, f"objective.{k}", why)
    if limits.safety_factor is not None:
        raise ConfigError(src, "constraints.structure", "the stress rows on soil are not built "
                          "yet (they take the rigid wheel's torques)")
    if rover.wheel_width is None:
        raise ConfigError(rover.source, "wheel.width", f"the terrain {terrain.name!r} is soft "
                          "soil, which needs the rim's width: add wheel.width (m)")


log = logging.getLogger("rover_opt")


def check_soil_course(src: str, grounds: list[tuple[str, Terrain, float]],
                      weights: dict[str, float], aggregate: str, friction_given: bool,
                      course: bool) -> None:
    """Refuse what a study's ``grounds`` ((name, terrain, weight) each; one without a
    ``course``) cannot mean on soft ground (and warn of a friction constraint where every
    terrain is soft: it is not used): in a course a soil objective that no soft terrain of
    weight > 0 carries, and with ``aggregate: worst`` a rigid terrain that carries none of the
    objectives (always the worst, at 0).

    Raises
    ------
    ConfigError
        Naming the study file and the key.
    """
    asked = [k for k in SOIL_OBJECTIVES if weights.get(k, 0) > 0]
    soft = [(n, w) for n, t, w in grounds if t.soil is not None]
    if friction_given and soft and len(soft) == len(grounds):
        # A warning, not a refusal: a study moved onto soil (a compare's soil course) keeps
        # the constraints it was written with.
        log.warning("%s: constraints.friction is not used on soft soil: each wheel's pull is "
                    "the soil's, within the rover's ground.max_slip", src)
    if course and aggregate in ("mean", "cvar") and soft and len(soft) < len(grounds):
        # One sample's objective must mean the same on every terrain: on rigid ground the
        # soil's objectives and losses do not exist.
        raise ConfigError(src, "aggregate", f"{aggregate} over terrains of soft and rigid "
                          "ground: their objectives differ (the soil's apply on soft terrains "
                          "only); use sum or worst, or one kind of ground")
    if not course or not asked or not soft:
        return
    if not any(w > 0 for _, w in soft):
        raise ConfigError(src, "terrains", f"objective {asked[0]} applies on soft terrains "
                          "only, and none of them has a weight > 0")
    others = [k for k, w in weights.items() if w > 0 and k not in SOIL_OBJECTIVES]
    rigid = [n for n, t, _ in grounds if t.soil is None]
    if aggregate == "worst" and rigid and not others:
        raise ConfigError(src, "aggregate", f"worst over the terrains: {rigid[0]} is rigid and "
                          f"carries none of the objectives ({', '.join(asked)} apply on soft "
                          "terrains only), so it would always be the worst at 0; weight an "
                          "objective it has too (e.g. energy), or use aggregate: sum")


def soil_ground(model: RoverModel, weights: dict[str, float], backoff: float,
                extras: tuple[str, ...] = ()) -> SoilGround | None:
    """The soil a study's NLP carries (None on rigid ground): the terrain's, the slip limit
    backed off like the other limits, the margin when weighted or swept (``extras``).

    Raises
    ------
    ConfigError
        The rover has no ``wheel.width`` (or one outside a rim's range).
    """
    soil = model.terrain.soil
    if soil is None:
        return None
    soil_wheel(model)  # the width is there and plausible
    mass = float(model.cg(c=[0.0] * model.nc, theta=model.theta0)["mass"])
    floor = LOAD_FLOOR_SHARE * GRAVITY * mass / float(sum(model.counts))
    return SoilGround(soil, model.rover.ground.max_slip * (1 - backoff),
                      margin="drawbar_margin" in weights or "drawbar_margin" in extras,
                      load_floor=floor)


#: The soil metrics of a re-run (beside :data:`~rover_opt.design.verify.METRIC_NAMES`).
SOIL_METRIC_NAMES = ("max_sinkage_m", "max_slip", "min_drawbar_margin", "soil_energy_J")

#: The friction coefficient the rigid re-run of a design on soil uses: none limits it (the
#: soil decides each wheel's pull; the rigid traction QP only gives the states' energy).
UNLIMITED_MU = 1e3


def rigid_limits(limits: Limits, soft: bool) -> Limits:
    """The limits of the rigid re-run: a design on soil has no Coulomb friction limit."""
    return dataclasses.replace(limits, mu=UNLIMITED_MU) if soft else limits


#: The controller on soil a design for one objective assumes (its re-run's; energy and the
#: rest: the least drive power).
AIM_OF = {"sinkage": "sinkage", "slip": "slip", "drawbar_margin": "margin"}


def soil_control(weights: dict[str, float], bounds: dict[str, float] | None = None,
                 max_slip: float | None = None, backoff: float = 0.0) -> dict:
    """The controller on soil that an NLP solved for ``weights`` with ε-``bounds`` assumes:
    its aim (the one soil objective weighted alone, else the least power) and the bounds as
    its own (a slip bound as its slip limit, within the rover's ``max_slip``), eased by the
    study's ``backoff`` as its limits are (the NLP holds them at the nodes only)."""
    asked = [k for k, w in weights.items() if w > 0]
    out: dict = {"aim": AIM_OF.get(asked[0], "power") if len(asked) == 1 else "power"}
    for k, v in (bounds or {}).items():
        if k == "slip":
            v = v * (1 + backoff)
            out["max_slip"] = v if max_slip is None else min(v, max_slip)
        elif k == "sinkage":
            out["sinkage_cap"] = v * (1 + backoff)
        elif k == "drawbar_margin":
            out["margin_floor"] = v - backoff * max(abs(v), 0.01)
    return out


def rerun_on_soil(model: RoverModel, theta: np.ndarray, xs: np.ndarray, C: np.ndarray,
                  speed: float, limits: Limits, progress: bool = False,
                  control: dict | None = None) -> dict:
    """§18.2's controller (optimal, or equal torques with ``limits.torques``) at the re-run's
    states: the soil's loss energy (J), peak torque, largest sinkage and slip, least margin,
    and a violation per stretch without forces. Returns a dict: ``metrics`` (by
    :data:`SOIL_METRIC_NAMES`, with ``energy_J`` the lost energy and ``peak_torque_Nm``),
    ``violations`` (list of str) and ``feasible``."""
    from rover_opt.analysis.soil import soil_profile

    mode = "equal" if limits.torques == "equal" else "optimal"
    ctrl = dict(control or {})
    max_slip = ctrl.pop("max_slip", model.rover.ground.max_slip)
    bar = Progress(len(xs), f"re-run on soil ({mode})", enabled=progress)
    try:
        prof = soil_profile(model, soil_wheel(model, theta), lambda x: model.terrain.soil,
                            speed, max_slip=max_slip, theta=theta, progress=bar,
                            states=(xs, C), modes=(mode,), N_min=limits.N_min, control=ctrl)
    finally:
        bar.close()
    d = prof.by_mode[mode]
    ok = d["success"]
    summary = prof.summary()[mode]
    energy = float(np.dot(prof.dt, d["loss_W"])) if ok.all() else math.inf
    ref = model.kin.position_name
    viol = [f"{ref}={a:.3f}..{b:.3f} m on soil: {why}" for (a, b), why in
            zip(summary["infeasible_stretches"], summary["stuck_because"], strict=True)]

    def val(key: str) -> float:
        v = summary[key]["value"]
        return math.nan if v is None else float(v)

    out = {"soil_energy_J": energy, "max_sinkage_m": val("max_sinkage_m"),
           "max_slip": val("max_slip"), "min_drawbar_margin": val("min_drawbar_margin"),
           "peak_torque_Nm": float(np.nanmax(np.abs(d["torque_Nm"]) / model.counts))
           if ok.any() else math.nan}
    return {"metrics": out, "violations": viol, "feasible": bool(ok.all())}


def apply_soil(m: Metrics, soil: dict) -> Metrics:
    """The rigid re-run's metrics ``m`` with the soil's: the energy (and per metre) and the
    peak torque are the soil's, the friction and battery metrics (no Coulomb friction on
    soil; the battery's power takes the rigid torques) NaN, the
    soil's metrics in ``m.soil``, its violations added."""
    s = soil["metrics"]
    per_m = m.energy_J_per_m / m.energy_J if m.energy_J else math.nan  # 1 / distance
    m.energy_J, m.energy_J_per_m = s["soil_energy_J"], s["soil_energy_J"] * per_m
    m.peak_torque_Nm = s["peak_torque_Nm"]
    m.max_friction_use = m.mu_required_optimal = m.mu_required_equal = math.nan
    m.battery_energy_J = m.battery_energy_J_per_m = math.nan  # not built on soil
    m.soil = {k: s[k] for k in SOIL_METRIC_NAMES}
    m.violations += soil["violations"]
    m.feasible = m.feasible and soil["feasible"]
    return m


__all__ = ["AIM_OF", "NOT_ON_SOIL", "SOIL_METRIC_NAMES", "apply_soil", "check_soil_course",
           "check_soil_study", "rerun_on_soil", "rigid_limits", "soil_control", "soil_ground"]
