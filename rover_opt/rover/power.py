"""The battery's power (docs/model.md §17.5): what the motors draw for the torques the
dynamics asks of them, with the drive's losses and its limited regeneration.

One formula serves the design NLP (CasADi, smooth) and the re-run (NumPy, exact)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from rover_opt.rover.description import RoverDescription

#: Widths of the smooth |x| = √(x² + δ²) − δ in the NLP's battery power: δ_P for the braking
#: split of the electrical power (W), δ_ω for the Coulomb friction's |ω| (rad/s). Both far
#: below any power or wheel rate that matters; the re-run uses the exact kinks.
SMOOTH_POWER = 1e-2
SMOOTH_RATE = 1e-3


def battery_power(rover: RoverDescription, tau: Any, omega: Any, n: Any, smooth: bool) -> Any:
    """The battery's power, W (docs/model.md §17.5): per planar wheel j with n_j motors,
    P_j = τ_j·ω_j + c·τ_j²/n_j + n_j·(τ_C·|ω_j| + b·ω_j²) (mechanical, copper loss, gearbox
    friction), of which a braking motor (P_j < 0) returns η·P_j; plus the housekeeping P0.

    ``tau`` (N·m per planar wheel) and ``omega`` (rad/s, the wheel relative to its carrier)
    are CasADi or NumPy arrays (last axis: wheels); ``smooth`` rounds the kinks of |ω| and of
    the braking split (the NLP's version). With η = 1, no friction and P0 = 0 this is the
    copper loss plus the mechanical power, exactly.
    """
    mo, bat = rover.motors, rover.battery
    num = not smooth
    sq = np.sqrt if num else ca.sqrt

    def absval(x: Any, d: float) -> Any:
        return np.abs(x) if num else sq(x**2 + d**2) - d

    P = tau * omega + mo.loss_coefficient * tau**2 / n
    if mo.friction_torque:
        P = P + n * mo.friction_torque * absval(omega, SMOOTH_RATE)
    if mo.viscous_friction:
        P = P + n * mo.viscous_friction * omega**2
    eta = bat.regen_efficiency
    if eta != 1.0:  # ½(1+η)·P + ½(1−η)·|P| = P where P > 0, η·P where P < 0
        P = 0.5 * (1 + eta) * P + 0.5 * (1 - eta) * absval(P, SMOOTH_POWER)
    total = P.sum(axis=-1) if num else ca.sum1(P)
    return total + bat.housekeeping_power


__all__ = ["SMOOTH_POWER", "SMOOTH_RATE", "battery_power"]
