"""The design space: which parameters are free, their bounds and scaling (docs/model.md §8)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from rover_opt.core.errors import ConfigError

if TYPE_CHECKING:
    from rover_opt.rover.dynamics import RoverModel


@dataclass(frozen=True)
class DesignVariable:
    """One design parameter: ``free`` ones are decision variables within [lower, upper]
    (units of the parameter)."""

    name: str
    initial: float
    lower: float = -math.inf
    upper: float = math.inf
    free: bool = True

    def bound_at(self, value: float, rtol: float = 1e-6) -> str | None:
        """'lower' or 'upper' if ``value`` sits at that bound (to ``rtol`` of its size),
        else None."""
        tol = rtol * max(1.0, abs(value))
        if abs(value - self.lower) <= tol:
            return "lower"
        if abs(value - self.upper) <= tol:
            return "upper"
        return None


class DesignSpace:
    """The free parameters of a design problem, scaled: θ_k = scale_k·d_k.

    Parameters
    ----------
    model : RoverModel
    variables : list of DesignVariable
        Parameters the study names; those not listed keep the model's values.

    Attributes
    ----------
    free : list of DesignVariable
        The decision variables, in the study's order (the order of ``d``).
    theta_init : ndarray
        All parameters at the initial design, in the description's order.
    scale : ndarray
        max(|initial|, 0.01) per free variable.
    """

    def __init__(self, model: RoverModel, variables: list[DesignVariable]):
        names = model.rover.parameter_names
        for v in variables:
            if v.name not in names:
                raise ConfigError(model.rover.source, f"parameters.{v.name}",
                                  "not a parameter of the rover")
        self.names = names
        self.variables = list(variables)
        self.free = [v for v in variables if v.free]
        theta = model.theta0.copy()
        for v in variables:
            theta[names.index(v.name)] = v.initial
        self.theta_init = theta
        self.scale = np.array([max(abs(v.initial), 1e-2) for v in self.free])
        self.free_idx = [names.index(v.name) for v in self.free]

    @property
    def n_free(self) -> int:
        return len(self.free)

    def theta_of(self, d: Any) -> Any:
        """Parameter vector from the scaled free design vector (symbolic or numeric)."""
        sel = ca.DM.zeros(len(self.theta_init), self.n_free)
        for k, i in enumerate(self.free_idx):
            sel[i, k] = self.scale[k]
        mask = np.ones(len(self.theta_init))
        mask[self.free_idx] = 0
        return ca.DM(self.theta_init * mask) + ca.mtimes(sel, d)

    def theta_numeric(self, d: np.ndarray) -> np.ndarray:
        """:meth:`theta_of` for a numeric ``d``, as an array."""
        return np.asarray(self.theta_of(ca.DM(d))).ravel()

    def d_init(self) -> np.ndarray:
        """The scaled free variables at the initial design."""
        return self.theta_init[self.free_idx] / self.scale

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Scaled lower and upper bounds of ``d``."""
        lo = np.array([v.lower for v in self.free]) / self.scale
        hi = np.array([v.upper for v in self.free]) / self.scale
        return lo, hi

    def design(self, theta: np.ndarray) -> dict[str, float]:
        """All parameter values by name."""
        return {nm: float(theta[i]) for i, nm in enumerate(self.names)}
