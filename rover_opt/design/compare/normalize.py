"""A comparison's ``normalize:``: every rover brought to one total mass and wheel radius (one
parameter, the body mass by default, makes up the mass difference), and to the same motors or
to motors of the same strength per weight (docs/model.md §12)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rover_opt.core.config import brief, keys, mapping, number
from rover_opt.core.errors import ConfigError
from rover_opt.rover.parameter_values import check_parameter_values, total_mass
from rover_opt.rover.rover_file import rover_from_dict

GRAVITY = 9.81  # m/s², as the model's
#: ``normalize.motors``: ``same`` gives every rover the reference rover's motors; ``per_weight``
#: scales them so that every rover has the reference's stall pull per weight and no-load
#: ground speed (:func:`normalize_motors`).
MOTOR_MODES = ("same", "per_weight")
MOTOR_KEYS = ("stall_torque", "no_load_speed", "loss_coefficient", "friction_torque",
              "viscous_friction")


@dataclass(frozen=True)
class Normalization:
    """Every rover of a comparison brought to one total mass (kg) and wheel radius (m); the
    parameter ``mass`` (per rover name, or ``"*"`` for all) makes up the mass difference.
    ``motors`` (one of :data:`MOTOR_MODES`, or None to keep each rover's) is relative to the
    first rover of the comparison, after its mass and radius are normalized."""

    total_mass: float | None = None
    wheel_radius: float | None = None
    mass: dict[str, str] = field(default_factory=lambda: {"*": "m_body"})
    motors: str | None = None

    def parameter(self, rover_name: str) -> str:
        return self.mass.get(rover_name, self.mass.get("*", "m_body"))


def stall_pull_per_weight(rover: Any) -> float:
    """Σ_j n_j·τ_s / (r·M·g): the pull all motors give at stall over the rover's weight
    (dimensionless; n_j the physical wheels of planar wheel j, τ_s the stall torque per
    physical wheel, r the wheel radius, M the total mass)."""
    r = rover.parameters[rover.wheel_radius]
    return sum(rover.counts) * rover.motors.stall_torque / (r * total_mass(rover) * GRAVITY)


def no_load_ground_speed(rover: Any) -> float:
    """ω0·r: the ground speed of a wheel at its motor's no-load speed, m/s."""
    return rover.motors.no_load_speed * rover.parameters[rover.wheel_radius]


def normalize_motors(rover: Any, reference: Any, mode: str, src: str,
                     key: str = "normalize.motors") -> Any:
    """``rover`` with the motors of ``reference`` (``mode`` 'same') or with motors of the same
    strength per weight (``per_weight``).

    ``per_weight`` makes each physical wheel's motor k reference motors side by side behind a
    gearbox of ratio g = r/r_ref, with k = (M·n_ref)/(M_ref·n) (M the total mass, n the physical
    wheels, r the wheel radius): so the stall pull per weight Σ n·τ_s/(r·M·g) and the no-load
    ground speed ω0·r are the reference's, and at the same pull per weight the copper loss per
    weight is too. Torques (τ_s, τ_C) scale by k·g, ω0 by 1/g, the copper-loss coefficient c by
    1/(k·g²) and the viscous coefficient b by k·g².

    Raises
    ------
    ConfigError
        Naming ``key`` when the rover with those motors is not a valid rover (e.g. a no-load
        speed below the wheels' rate at its drive speed).
    """
    m = reference.motors
    if mode == "same":
        new = {k: getattr(m, k) for k in MOTOR_KEYS}
    else:
        g = rover.parameters[rover.wheel_radius] / reference.parameters[reference.wheel_radius]
        k = (total_mass(rover) * sum(reference.counts)) / (total_mass(reference)
                                                          * sum(rover.counts))
        new = {"stall_torque": m.stall_torque * k * g, "no_load_speed": m.no_load_speed / g,
               "loss_coefficient": m.loss_coefficient / (k * g * g),
               "friction_torque": m.friction_torque * k * g,
               "viscous_friction": m.viscous_friction * k * g * g}
    d = rover.to_dict()
    d["motors"] = new
    try:
        return rover_from_dict(d, rover.source)
    except ConfigError as e:
        raise ConfigError(src, key, f"rover '{rover.name}' with the motors of "
                          f"'{reference.name}' ({mode}): {e.key}: {e.message}") from None


def normalize_rover(rover: Any, norm: Normalization, src: str, key: str = "normalize") -> Any:
    """``rover`` with its wheel radius set and its mass parameter solved for the total mass
    (its motors: :func:`normalize_motors`, once the first rover is known).

    Raises
    ------
    ConfigError
            The mass parameter is not a parameter of the rover, the total mass does not depend
        on it linearly, or the mass it would need is not > 0.
    """
    values = dict(rover.parameters)
    where = f"rover '{rover.name}' ({rover.source})"
    if norm.wheel_radius is not None:
        values[rover.wheel_radius] = norm.wheel_radius  # a description names it by parameter
    if norm.total_mass is not None:
        p = norm.parameter(rover.name)
        if p not in values:
            raise ConfigError(src, f"{key}.mass", f"{where} has no parameter {p!r}; name the "
                              "parameter that makes up the mass (e.g. {mass: {" + rover.name +
                              ": <parameter>}})")
        m0 = total_mass(rover, values)
        m1 = total_mass(rover, {**values, p: values[p] + 1.0})
        slope = m1 - m0
        if abs(slope) < 1e-12:
            raise ConfigError(src, f"{key}.mass", f"the total mass of {where} does not depend "
                              f"on {p}")
        new = values[p] + (norm.total_mass - m0) / slope
        values[p] = new
        if abs(total_mass(rover, values) - norm.total_mass) > 1e-9 * norm.total_mass:
            raise ConfigError(src, f"{key}.mass", f"the total mass of {where} is not linear in "
                              f"{p}; name a mass parameter")
        if new <= 0:
            raise ConfigError(src, f"{key}.total_mass", f"{where} weighs {m0:g} kg; "
                              f"{norm.total_mass:g} kg would need {p} = {new:g}")
    check_parameter_values(rover, values, src, param_key=lambda n: f"{key} ({n} of "
                           f"{rover.name})", expr_key=lambda k: key)
    return rover.with_parameters(**{k: v for k, v in values.items()
                                    if v != rover.parameters[k]})


def parse_normalization(src: str, raw: Any) -> Normalization | None:
    """``normalize: {total_mass, wheel_radius, mass, motors}`` of a compare file, or None."""
    if raw is None:
        return None
    d = mapping(src, "normalize", raw)
    keys(src, "normalize", d, {"total_mass", "wheel_radius", "mass", "motors"})
    if not d:
        raise ConfigError(src, "normalize", "give total_mass and/or wheel_radius (and/or "
                          "motors: same | per_weight)")
    m = number(src, "normalize.total_mass", d["total_mass"], positive=True, hi=1e5, unit="kg") \
        if "total_mass" in d else None
    r = number(src, "normalize.wheel_radius", d["wheel_radius"], positive=True, hi=1.0,
               unit="m") if "wheel_radius" in d else None
    mass = d.get("mass", "m_body")
    if isinstance(mass, str):
        mass = {"*": mass}
    mass = mapping(src, "normalize.mass", mass)
    for k, v in mass.items():
        if not isinstance(v, str) or not v.strip():
            raise ConfigError(src, f"normalize.mass.{k}", f"must be a parameter name, got "
                              f"{brief(v)}")
    if "mass" in d and m is None:
        raise ConfigError(src, "normalize.mass", "goes with total_mass")
    motors = d.get("motors")
    if motors is not None and motors not in MOTOR_MODES:
        raise ConfigError(src, "normalize.motors", f"unknown {brief(motors)}; allowed: same "
                          "(every rover the first rover's motors) or per_weight (motors of the "
                          "first rover's stall pull per weight and no-load ground speed)")
    return Normalization(m, r, {str(k): v.strip() for k, v in mass.items()}, motors)


def keep_normalized(src: str, i: int, study: dict, norm: Normalization, rover: Any) -> None:
    """A study may not free (or set) what the normalization fixed."""
    fixed = [p for p, on in ((rover.wheel_radius, norm.wheel_radius is not None),
                             (norm.parameter(rover.name), norm.total_mass is not None)) if on]
    design = study.get("design")
    for p in fixed:
        if isinstance(design, dict) and p in design:
            raise ConfigError(src, f"studies[{i}]", f"its design lists {p}, which normalize "
                              "fixes for every rover; drop it from the study's design")


__all__ = ["GRAVITY", "MOTOR_MODES", "Normalization", "keep_normalized",
           "no_load_ground_speed", "normalize_motors", "normalize_rover",
           "parse_normalization", "stall_pull_per_weight", "total_mass"]
