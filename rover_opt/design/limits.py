"""The limits of a design's constraints (docs/model.md §8): normal force, friction, motors,
clearance, wheel gap, transmission angle, spring stroke and part, and envelope, with the
back-off the NLP uses at its nodes. Below both the NLP and the checks, which compare measures
with them."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rover_opt.rover.description import RoverDescription


@dataclass(frozen=True)
class Limits:
    """Constraint settings (None disables a constraint). Units: N, m, degrees.

    ``mu`` and ``N_min`` have no defaults of their own: they belong to the rover's ground
    (:meth:`for_rover`).
    """

    N_min: float
    mu: float
    motor: bool = True
    clearance: float | None = 0.02
    wheel_gap: float | None = 0.005
    transmission_deg: float | None = 20.0
    spring_min: float | None = None
    spring_max: float | None = None
    #: The share of each spring part's capacity (largest extension, compression and force of
    #: the rover's ``springs[].part``) a design may use; None: the parts' limits are not
    #: imposed. Rovers without part limits have no such rows.
    spring_part: float | None = 1.0
    #: The rover's largest mass, kg (None: any); exact, so never backed off.
    max_mass: float | None = None
    #: Every structured link's stress at most yield / safety_factor (None: not imposed; the
    #: re-run's structural margin is then measured against yield itself).
    safety_factor: float | None = None
    max_length: float | None = None
    max_height: float | None = None
    #: The steepest side slope (deg) the rover must stand on at every state without tipping
    #: about its support polygon, its suspension locked (docs/model.md §19; None: not
    #: imposed). Needs the rover's three_d.track.
    side_slope_locked_deg: float | None = None
    #: The same with the suspension free: until a wheel of a pair lifts (§19.1).
    side_slope_deg: float | None = None
    rate_factor: float | None = 3.0
    continuity: float = 2e-3
    #: 'optimal': any torques (a traction controller); 'equal': τ_j = n_j·s at every node
    #: (no controller), in the NLP and in the verification.
    torques: str = "optimal"
    #: The share of the motors' torque–speed limit the NLP may use (a free speed profile
    #: leaves the speed loop a margin to correct with).
    motor_share: float = 1.0

    @classmethod
    def for_rover(cls, rover: RoverDescription, **overrides: Any) -> Limits:
        """Limits with μ and N_min from the rover's ``ground`` block, other fields default."""
        return cls(**{"N_min": rover.ground.N_min, "mu": rover.ground.mu, **overrides})

    def tightened(self, frac: float, load: float) -> Limits:
        """Limits backed off by a fraction so that a design that meets them at the nodes
        also meets the originals between nodes (the verification uses the originals).
        ``load`` (N) scales the back-off of N_min."""
        def shrink(v: float | None) -> float | None:
            return None if v is None else v * (1 - frac)

        def grow(v: float | None, floor: float) -> float | None:
            return None if v is None else v + frac * max(abs(v), floor)

        return replace(self, N_min=self.N_min + frac * load, mu=self.mu * (1 - frac),
                       clearance=grow(self.clearance, 0.1), wheel_gap=grow(self.wheel_gap, 0.1),
                       transmission_deg=grow(self.transmission_deg, 10.0),
                       spring_min=grow(self.spring_min, 0.1), spring_max=shrink(self.spring_max),
                       spring_part=shrink(self.spring_part),
                       safety_factor=None if self.safety_factor is None
                       else self.safety_factor * (1 + frac),
                       max_length=shrink(self.max_length), max_height=shrink(self.max_height),
                       side_slope_locked_deg=None if self.side_slope_locked_deg is None
                       # On a scale of 10°, not of the angle: the tip-over angle varies
                       # smoothly along the route, and 8 % of 50° would be 4°.
                       else min(self.side_slope_locked_deg + frac * 10.0, 89.0),
                       # The free side slope changes faster along a route (a bogie wheel
                       # unloading): on a scale of 25°.
                       side_slope_deg=None if self.side_slope_deg is None
                       else min(self.side_slope_deg + frac * 25.0, 89.0))
