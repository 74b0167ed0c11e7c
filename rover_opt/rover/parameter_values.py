"""The check of a description's parameter values: every mass, inertia, stiffness, free length,
radius and spring part a description writes as an expression must come out finite and within
its limits at the values given (the description's own, a study's initial design, or the bounds
of its free parameters)."""

from __future__ import annotations

from collections.abc import Callable, Mapping

from rover_opt.core.errors import ConfigError
from rover_opt.core.expr import ExprError, value
from rover_opt.rover.description import (
    MAX_MAGNITUDE,
    MAX_WHEEL_RADIUS,
    MIN_WHEEL_RADIUS,
    RoverDescription,
    Spring,
    physical_quantities,
)


def check_parameter_values(rover: RoverDescription, values: Mapping[str, float], source: str,
                           param_key: Callable[[str], str] | None = None,
                           expr_key: Callable[[str], str] | None = None) -> None:
    """Refuse parameter values at which a description is impossible.

    Every expression must have a finite real value; every physical quantity
    (:func:`physical_quantities`) must be > 0 whatever ``positive`` says; the wheel radius must
    be in [``MIN_WHEEL_RADIUS``, ``MAX_WHEEL_RADIUS``] m and every expression at most
    ``MAX_MAGNITUDE`` in size; parameters listed under ``positive`` must be > 0.

    Parameters
    ----------
    rover : RoverDescription
    values : mapping of str to float
        A value for every parameter (SI units).
    source : str
        The file to name in the error.
    param_key, expr_key : callable, optional
        Map a parameter name, or the key of an expression in the description, to the key
        reported (default ``parameters.<name>`` and the key itself).

    Raises
    ------
    ConfigError
    """
    pk = param_key or (lambda n: f"parameters.{n}")
    ek = expr_key or (lambda k: k)

    def fail(key: str, msg: str) -> ConfigError:
        rk = ek(key)
        return ConfigError(source, rk, msg if rk == key else f"{key}: {msg}")

    r = values[rover.wheel_radius]
    if not MIN_WHEEL_RADIUS <= r <= MAX_WHEEL_RADIUS:
        raise ConfigError(source, pk(rover.wheel_radius), f"must be in [{MIN_WHEEL_RADIUS:g}, "
                          f"{MAX_WHEEL_RADIUS:g}] m (the wheel radius), got {r:g}")
    for name, v in values.items():
        if abs(v) > MAX_MAGNITUDE:
            raise ConfigError(source, pk(name), f"must be in [-{MAX_MAGNITUDE:g}, "
                              f"{MAX_MAGNITUDE:g}], got {v:g}")
    for key, e, what in physical_quantities(rover)[1:]:
        v = _value(e, values, key, fail)
        if v > 0:
            continue
        name = e.strip() if isinstance(e, str) else None
        if name in values:
            raise ConfigError(source, pk(name), f"must be > 0 ({what}, used as {key}), got {v:g}")
        if name is None:
            raise fail(key, f"must be > 0 ({what}), got {v:g}")
        raise fail(key, f"must be > 0 ({what}); '{e}' = {v:g} at the parameter values")
    for i, sp in enumerate(rover.springs):
        # 0 is allowed: no initial tension; a compression spring that may not extend (it would
        # lift off its seat), or an extension spring that may not be squeezed.
        for key, e, what in ((f"springs[{i}].initial_tension", sp.initial_tension,
                              "an extension spring's preload, N"),
                             (f"springs[{i}].part.max_extension", sp.part.max_extension,
                              "a spring's largest extension, m"),
                             (f"springs[{i}].part.max_compression", sp.part.max_compression,
                              "a spring's largest compression, m")):
            if e is not None and _value(e, values, key, fail) < 0:
                raise fail(key, f"must be >= 0 ({what}); '{e}' < 0 at the parameter values")
        _check_part(sp, i, values, fail)
    for name in rover.positive:
        if values[name] <= 0:
            raise ConfigError(source, pk(name), f"must be > 0 (listed under positive), got "
                              f"{values[name]:g}")
    for pname, p in rover.points.items():
        for i, e in enumerate(p.offset):
            _value(e, values, f"points.{pname}[2][{i}]", fail)


def _check_part(sp: Spring, i: int, values: Mapping[str, float],
                fail: Callable[[str, str], ConfigError]) -> None:
    """A spring part that can be built: it squeezes by less than its free length, moves at
    all, and its initial tension is within its largest force."""
    key = f"springs[{i}].part"
    p = sp.part
    l0 = _value(sp.free_length, values, f"springs[{i}].free_length", fail)
    if p.max_compression is not None:
        c = _value(p.max_compression, values, key + ".max_compression", fail)
        if c >= l0:
            raise fail(key + ".max_compression", f"must be below the free length ({l0:g} m): a "
                       f"spring cannot be squeezed by {c:g} m")
        if c == 0 and p.max_extension is not None and \
                _value(p.max_extension, values, key + ".max_extension", fail) == 0:
            raise fail(key, "max_extension and max_compression are both 0: that spring cannot "
                       "move (leave one out, or give it room)")
    if p.max_force is not None:
        F_i = _value(sp.initial_tension, values, f"springs[{i}].initial_tension", fail)
        F = _value(p.max_force, values, key + ".max_force", fail)
        if F_i >= F:
            raise fail(f"springs[{i}].initial_tension", f"must be below the part's max_force "
                       f"({F:g} N), got {F_i:g}")


def _value(e: str | float, values: Mapping[str, float], key: str,
           fail: Callable[[str, str], ConfigError]) -> float:
    try:
        v = value(e, values)
    except ExprError as err:
        raise fail(key, str(err)) from None
    if abs(v) > MAX_MAGNITUDE:
        raise fail(key, f"must be in [-{MAX_MAGNITUDE:g}, {MAX_MAGNITUDE:g}]; '{e}' = {v:g} at "
                   "the parameter values")
    return v



def total_mass(rover: RoverDescription, values: Mapping[str, float] | None = None) -> float:
    """The rover's total mass at parameter ``values`` (default its own), kg: its bodies and
    every physical wheel (count × wheel mass); the numeric twin of
    :func:`~rover_opt.rover.structure.total_mass_function`."""
    v = rover.parameters if values is None else values
    return float(sum(value(b.mass, v) for b in rover.bodies)
                 + sum(w.count for w in rover.wheels) * value(rover.wheel_mass, v))


def check_normal_floor(rover: RoverDescription, N_min: float, values: Mapping[str, float],
                       source: str, key: str) -> None:
    """Refuse a least normal force N_min (N, per wheel of the planar model) that no state can
    meet: on flat ground at a steady speed, where every route starts, the wheels' normal forces
    add up to the weight m·g, so one of the n wheels carries at most m·g/n.

    Raises
    ------
    ConfigError
        Naming ``key`` in ``source``, with the largest N_min the rover's weight allows.
    """
    from rover_opt.rover.terms import GRAVITY

    if N_min <= 0:
        return
    try:
        mass = total_mass(rover, values)
    except ExprError:
        return  # a bad mass expression is check_parameter_values' to name
    n = len(rover.wheels)
    weight = mass * GRAVITY
    if N_min * n > weight * (1 + 1e-9):
        raise ConfigError(source, key, (
            f"{N_min:g} N on each of the {n} wheels is more than the rover's weight "
            f"{weight:.4g} N ({mass:.4g} kg) can give: on flat ground the wheels share exactly "
            f"the weight, so some wheel always has less; at most {weight / n:.4g} N"))


__all__ = ["check_normal_floor", "check_parameter_values", "total_mass"]
