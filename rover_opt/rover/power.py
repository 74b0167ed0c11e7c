"""The battery's power (docs/model.md §17.5): what the motors draw for the torques the
dynamics asks of them, with the drive's losses and its limited regeneration.

One formula serves the design NLP (CasADi, smooth) and the re-run (NumPy, exact)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from rover_opt.rover.description import RoverDescription

#: Width of the smooth |ω| = √(ω² + δ²) − δ of the Coulomb friction in the NLP, rad/s: far
#: below any wheel rate of a moving rover (the re-run uses the exact |ω|).
SMOOTH_RATE = 1e-3


def motor_power(rover: RoverDescription, tau: Any, omega: Any, n: Any, smooth: bool) -> Any:
    """Electrical power of each planar wheel's motors, W: P_j = τ_j·ω_j + c·τ_j²/n_j +
    n_j·(τ_C·|ω_j| + b·ω_j²) (mechanical, copper loss, gearbox friction; docs/model.md §17.5).

    ``tau`` (N·m per planar wheel), ``omega`` (rad/s, the wheel relative to its carrier) and
    ``n`` (motors per planar wheel) are CasADi or NumPy arrays (last axis: wheels); ``smooth``
    rounds |ω| (the NLP's version).
    """
    mo = rover.motors
    P = tau * omega + mo.loss_coefficient * tau**2 / n
    if mo.friction_torque:
        a = np.abs(omega) if not smooth else ca.sqrt(omega**2 + SMOOTH_RATE**2) - SMOOTH_RATE
        P = P + n * mo.friction_torque * a
    if mo.viscous_friction:
        P = P + n * mo.viscous_friction * omega**2
    return P


def battery_power(rover: RoverDescription, tau: Any, omega: Any, n: Any,
                  braking: Any = None) -> Any:
    """The battery's power, W (docs/model.md §17.5): the motors' power P_j
    (:func:`motor_power`), of which a braking motor (P_j < 0) returns η·P_j, plus the
    housekeeping P0: Σ_j [P_j + (1 − η)·max(−P_j, 0)] + P0.

    NumPy arrays (last axis: wheels) give the exact value. CasADi expressions give the NLP's
    version, which needs ``braking``, one unknown b_j ≥ 0 per wheel with b_j ≥ −P_j standing
    for max(−P_j, 0): exact wherever the battery's energy is minimized or bounded above (the
    least b_j is then chosen), with no kink for Ipopt. With η = 1, no friction and P0 = 0 this
    is the copper loss plus the mechanical power, exactly.
    """
    bat = rover.battery
    numeric = braking is None
    P = motor_power(rover, tau, omega, n, smooth=not numeric)
    eta = bat.regen_efficiency
    if eta != 1.0:
        P = P + (1 - eta) * (np.maximum(-P, 0.0) if numeric else braking)
    total = P.sum(axis=-1) if numeric else ca.sum1(P)
    return total + bat.housekeeping_power


__all__ = ["SMOOTH_RATE", "battery_power", "motor_power"]
