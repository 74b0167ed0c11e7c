"""Starting descriptions of the shipped topologies, scaled to a wheel radius and a mass
(``rover-opt new``; docs/model.md §3.8).

Each template (``data/templates/<topology>.yaml.in``) is a commented rover file at a reference
size, wheel radius R0 = 0.10 m and the template's own total mass M0, in which every number that
depends on the size is written ``${kind:value}``. A rover of radius R and total mass M is the
reference one scaled with s = R/R0 (lengths) and q = M/M0 (masses), by dimensional analysis:

=========  ====================================  =============================================
kind       factor                                so that
=========  ====================================  =============================================
length     s                                     the shape is the same (x_guess, track, width)
mass       q                                     every mass ratio is the same
inertia    q·s²                                  every radius of gyration scales with the shape
stiffness  q/s                                   a spring's force per weight at a given shape
torque     q·s                                   stall torque per (weight × radius) is the same
speed      √s                                    Froude number u²/(g·r) is the same
rate       1/√s                                  the no-load ground speed scales as the speed
loss       1/(q·s^1.5)                           copper loss per mechanical power, c·τ/ω
gain_p     q·√s                                  the PI loop's torque per speed error
gain_i     q                                     and per integrated error (m)
=========  ====================================  =============================================

Angles, μ and dimensionless numbers do not change. So the scaled rover, on a terrain scaled by s
(a terrain in wheel radii, docs/model.md §2), is the reference rover at another size: the same
quasi-static μ_req and, at the scaled speed, the same dynamic one; at the reference size its
motors drive it over the shipped bump.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from importlib import resources

import yaml

from rover_opt.core.config import label
from rover_opt.core.errors import ArgumentError, ConfigError
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.rover_file import rover_from_dict

#: The topologies ``rover-opt new`` writes, each with its reference total mass M0 (kg).
TOPOLOGIES = {"rocker-bogie": 32.0, "shrimp": 32.0, "four-wheel-bogie": 20.0}
REFERENCE_RADIUS = 0.10   # m, R0 of every template
#: The range of ``wheel_radius`` (m): from a toy to a large planetary rover (r ≈ 0.25–0.5 m).
#: At 2 m a shrimp's climb stopped with "μ_req did not converge in 200 LP steps" (a hostile
#: trial; 1 m climbs as the reference does, scaled): not offered until that is understood.
RADIUS_RANGE = (0.005, 1.0)
MASS_RANGE = (0.05, 1e5)  # kg

_FACTORS = {
    "length": lambda s, q: s,
    "mass": lambda s, q: q,
    "inertia": lambda s, q: q * s**2,
    "stiffness": lambda s, q: q / s,
    "torque": lambda s, q: q * s,
    "speed": lambda s, q: math.sqrt(s),
    "rate": lambda s, q: 1.0 / math.sqrt(s),
    "loss": lambda s, q: 1.0 / (q * s**1.5),
    "gain_p": lambda s, q: q * math.sqrt(s),
    "gain_i": lambda s, q: q,
}
_SCALED = re.compile(r"\$\{(\w+):([-+0-9.eE]+)\}")


@dataclass(frozen=True)
class Scaling:
    """A template's size: wheel radius R (m) and total mass M (kg), and the factors s = R/R0
    and q = M/M0 against its reference size."""

    topology: str
    wheel_radius: float
    mass: float

    @property
    def s(self) -> float:
        return self.wheel_radius / REFERENCE_RADIUS

    @property
    def q(self) -> float:
        return self.mass / TOPOLOGIES[self.topology]

    def factor(self, kind: str) -> float:
        """The factor of a quantity of ``kind`` (one of the table of the module docstring)."""
        return _FACTORS[kind](self.s, self.q)


def _positive(name: str, v: float | None, rng: tuple[float, float], unit: str) -> None:
    if v is None:
        return
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or not rng[0] <= v <= rng[1]:
        raise ArgumentError(name, f"must be a finite number in [{rng[0]:g}, {rng[1]:g}] "
                            f"{unit}, got {v!r}")


def scaling(topology: str, wheel_radius: float | None = None, mass: float | None = None
            ) -> Scaling:
    """The size of a template: ``wheel_radius`` (m, default 0.10) and total ``mass`` (kg,
    default the template's M0: 32 kg, the four-wheel-bogie 20 kg).

    Raises
    ------
    ArgumentError
        An unknown topology (``topology``), a radius or mass that is not a finite number within
        :data:`RADIUS_RANGE` or :data:`MASS_RANGE` (``wheel_radius``, ``mass``).
    """
    if topology not in TOPOLOGIES:
        raise ArgumentError("topology", f"unknown {topology!r}; allowed: "
                            + ", ".join(TOPOLOGIES))
    _positive("wheel_radius", wheel_radius, RADIUS_RANGE, "m")
    _positive("mass", mass, MASS_RANGE, "kg")
    return Scaling(topology, float(REFERENCE_RADIUS if wheel_radius is None else wheel_radius),
                   float(TOPOLOGIES[topology] if mass is None else mass))


def template_text(topology: str, name: str, wheel_radius: float | None = None,
                  mass: float | None = None) -> str:
    """The commented rover file of ``topology`` named ``name``, scaled to ``wheel_radius``
    (m) and total ``mass`` (kg) (see the module docstring), checked to load.

    Raises
    ------
    ArgumentError
        A bad topology, radius or mass (:func:`scaling`), or a ``name`` that is not a label
        (letters, digits, spaces and ``. _ + -``, starting with a letter or digit).
    """
    sc = scaling(topology, wheel_radius, mass)
    try:
        label("<name>", "name", name)
    except ConfigError as e:  # about a command-line value: the argument's error
        raise ArgumentError("name", e.message) from None
    raw = resources.files("rover_opt.rover").joinpath(
        f"data/templates/{topology}.yaml.in").read_text(encoding="utf-8")

    def scaled(m: re.Match) -> str:
        return _yaml_number(float(m.group(2)) * sc.factor(m.group(1)))

    note = (f"Wheel radius {sc.wheel_radius:g} m, total mass {sc.mass:g} kg: the reference "
            f"({REFERENCE_RADIUS:g} m, {TOPOLOGIES[topology]:g} kg) scaled by s = {sc.s:.6g}, "
            f"q = {sc.q:.6g}.")
    # Quoted where YAML reads it: `null`, `1e3` or `0x10` would load as no text at all.
    quoted = json.dumps(name, ensure_ascii=False)
    text = _SCALED.sub(scaled, raw.replace("name: ${name}", f"name: {quoted}")
                       .replace("${name}", name).replace("${scaling}", note))
    if "${" in text:  # a placeholder of an unknown kind: a template bug
        raise AssertionError(f"template {topology}: unknown placeholder in "
                             f"{text[text.index('${'):][:40]!r}")
    try:  # it loads as written
        rover_from_dict(yaml.safe_load(text), f"<template {topology}>")
    except ConfigError as e:  # a size beyond a description's limits (e.g. 1e5 kg on 5 mm)
        raise ArgumentError("mass", f"{sc.mass:g} kg on wheels of {sc.wheel_radius:g} m makes "
                            f"{e.key} of the {topology} {e.message}; choose a mass and radius "
                            "closer to the template's proportions") from None
    return text


def _yaml_number(v: float) -> str:
    """``v`` to 6 digits as YAML reads a float: YAML 1.1 takes ``9e-05`` for a text, so an
    exponent's mantissa gets a point (``9.0e-05``)."""
    t = f"{v:.6g}"
    if "e" in t and "." not in t:
        mant, exp = t.split("e")
        t = f"{mant}.0e{exp}"
    return t


def template(topology: str, name: str, wheel_radius: float | None = None,
             mass: float | None = None) -> RoverDescription:
    """The description :func:`template_text` writes, loaded."""
    text = template_text(topology, name, wheel_radius, mass)
    return rover_from_dict(yaml.safe_load(text), f"<template {topology}>")


__all__ = ["MASS_RANGE", "RADIUS_RANGE", "REFERENCE_RADIUS", "TOPOLOGIES", "Scaling",
           "scaling", "template", "template_text"]
