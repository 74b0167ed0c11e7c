"""Eq. 54's coefficients and the ground-force maps at assembled states (docs/model.md §5–6):
what :class:`~rover_opt.rover.dynamics.RoverModel` evaluates, as plain numbers."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

GRAVITY = 9.81


@dataclass(frozen=True)
class Terms:
    """Eq. 54's coefficients and the ground-force maps at one assembled state.

    Attributes
    ----------
    M : float
        Generalized mass, kg.
    N : float
        Velocity coefficient (N = ½·dM/dσ), kg/m.
    W : float
        Gravity coefficient (g·W is the weight's generalized force), kg.
    kK : float
        Spring term k·K, N.
    E : ndarray (nw,)
        Torque coefficients E_j = ∂(θ̇_carrier − φ̇_j)/∂u, 1/m.
    Nx0, Nx2 : ndarray (nw,)
        Normal forces at τ = 0: N_j = Nx0 + Nx2·u² + Ntau·τ, N and N·s²/m².
    Ntau : ndarray (nw, nw)
        ∂N_j/∂τ_k, 1/m.
    fx0, fx2, ftau : ndarray
        The same for the friction forces f_j (positive forward).
    G : ndarray (nc,)
        Rates dc/dσ along the reference wheel's arc length σ.
    g_s : float
        dx_ref/dσ.
    """

    M: Any
    N: Any
    W: Any
    kK: Any
    E: Any
    Nx0: Any
    Nx2: Any
    Ntau: Any
    fx0: Any
    fx2: Any
    ftau: Any
    G: Any
    g_s: Any

    def udot(self, u: float, tau: np.ndarray) -> float:
        """Acceleration from eq. 54: u̇ = (τ·E − N·u² − g·W − kK)/M, m/s²."""
        return float((np.dot(tau, self.E) - self.required_drive(u, 0.0)) / self.M)

    def required_drive(self, u: float, udot: float) -> float:
        """Right side of eq. 54, M·u̇ + N·u² + g·W + kK: the τ·E needed, N."""
        return float(self.M * udot + self.N * u**2 + GRAVITY * self.W + self.kK)

    def ground_forces(self, u: float, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normal and friction forces N_j, f_j (N) at speed ``u`` (m/s) and torques ``tau``
        (N·m), with u̇ from eq. 54."""
        tau = np.asarray(tau, dtype=float)
        return (self.Nx0 + self.Nx2 * u**2 + self.Ntau @ tau,
                self.fx0 + self.fx2 * u**2 + self.ftau @ tau)


TERM_NAMES = tuple(f.name for f in fields(Terms))
_SCALARS = ("M", "N", "W", "kK", "g_s")
_MATRICES = ("Ntau", "ftau")


@dataclass(frozen=True)
class RouteTerms:
    """:class:`Terms` at many states: the same fields with the state as first axis
    (M (n,), E (n, nw), Ntau (n, nw, nw), G (n, nc)…)."""

    M: np.ndarray
    N: np.ndarray
    W: np.ndarray
    kK: np.ndarray
    E: np.ndarray
    Nx0: np.ndarray
    Nx2: np.ndarray
    Ntau: np.ndarray
    fx0: np.ndarray
    fx2: np.ndarray
    ftau: np.ndarray
    G: np.ndarray
    g_s: np.ndarray

    def __len__(self) -> int:
        return len(self.M)

    def required_drive(self, u: np.ndarray, udot: np.ndarray) -> np.ndarray:
        """:meth:`Terms.required_drive` at every state (``u``, ``udot``: one per state), N."""
        return self.M * udot + self.N * u**2 + GRAVITY * self.W + self.kK

    def slice(self, lo: int, hi: int) -> RouteTerms:
        """The terms of states ``lo`` … ``hi − 1``."""
        return RouteTerms(**{k: getattr(self, k)[lo:hi] for k in TERM_NAMES})

    def at(self, i: int) -> Terms:
        """The terms of state ``i``."""
        return Terms(**{k: (float(getattr(self, k)[i]) if k in _SCALARS
                            else getattr(self, k)[i]) for k in TERM_NAMES})


__all__ = ["GRAVITY", "TERM_NAMES", "RouteTerms", "Terms"]
