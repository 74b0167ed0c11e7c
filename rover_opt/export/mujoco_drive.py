"""How the validation drives the MuJoCo rover (docs/model.md §13.2): the planar plan looked up
by where the rover is, the speed loop with anti-windup, and the first contacts the speed
check leaves out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: A wheel's first contact with a feature: its planar contact normal tilts beyond this from
#: the vertical (rad); the speed check skips CONTACT_WINDOW s either side of it.
CONTACT_TILT = math.radians(1.0)
CONTACT_WINDOW = 0.1


@dataclass(frozen=True)
class Plan:
    """The planar run along the reference wheel's path, looked up by position.

    Attributes
    ----------
    s_ref : ndarray (n,)
        The reference wheel's path parameter at each sample (increasing), m.
    sigma : ndarray (n,)
        Its centre's arc length from the route's start, m.
    columns : dict of str to ndarray (n,)
        Quantities along the route (torques, normal forces, pitch, …).
    """

    s_ref: np.ndarray
    sigma: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)

    def sigma_at(self, s_ref: float) -> float:
        """Arc length σ (m) where the reference wheel's path parameter is ``s_ref`` (m):
        where the rover is, not where the clock says it should be."""
        return float(np.interp(s_ref, self.s_ref, self.sigma))

    def at(self, sigma: float, name: str) -> float:
        """A planar quantity at arc length ``sigma`` (m), held at the route's ends."""
        return float(np.interp(sigma, self.sigma, self.columns[name]))


@dataclass
class SpeedLoop:
    """The PI loop on the reference wheel's speed, added to every wheel's feed-forward torque,
    with conditional integration: the integral stops growing while a motor that the
    correction pushes is at its torque–speed limit (else a rover held at an edge winds it up
    and runs away once over it), and |ki·z| stays below the stall torque.

    Parameters
    ----------
    kp : float
        N·m per m/s.
    ki : float
        N·m per m.
    stall_torque : float
        N·m.
    """

    kp: float
    ki: float
    stall_torque: float
    z: float = 0.0

    def torques(self, error: float, tau_ff: np.ndarray, limit: np.ndarray, dt: float
                ) -> np.ndarray:
        """The wanted torques of one control step, and the integral updated.

        Parameters
        ----------
        error : float
            Planned minus measured speed, m/s.
        tau_ff : ndarray (wheels,)
            Feed-forward torques, N·m.
        limit : ndarray (wheels,)
            Each motor's torque–speed limit now, N·m (≥ 0).
        dt : float
            Control period, s.

        Returns
        -------
        ndarray (wheels,)
            N·m (not clipped: the rig clips to the limit).
        """
        tau = tau_ff + self.kp * error + self.ki * self.z
        pushed = np.sign(error) * tau >= limit - 1e-12  # at the limit in the error's direction
        if error == 0.0 or not np.any(pushed):
            z_max = self.stall_torque / self.ki if self.ki > 0 else math.inf
            self.z = float(np.clip(self.z + error * dt, -z_max, z_max))
        return tau


def first_contacts(tilt: np.ndarray, sigma: np.ndarray, threshold: float = CONTACT_TILT
                   ) -> list[float]:
    """Arc lengths where a wheel first meets a feature: its planar contact normal tilts
    beyond ``threshold`` after having been within it (rising edges, one list for all wheels).

    Parameters
    ----------
    tilt : ndarray (n, wheels)
        Each wheel's contact-normal tilt from the vertical along the route, rad.
    sigma : ndarray (n,)
        The route's arc length, m.
    threshold : float
        rad.

    Returns
    -------
    list of float
        σ of every rising edge, m, sorted.
    """
    over = np.abs(np.asarray(tilt)) > threshold
    if over.ndim == 1:
        over = over[:, None]
    edges = over[1:] & ~over[:-1]
    return sorted(float(sigma[i + 1]) for i, _ in zip(*np.nonzero(edges), strict=True))


def outside_windows(t: np.ndarray, events: list[float], window: float = CONTACT_WINDOW
                    ) -> np.ndarray:
    """Mask of the times farther than ``window`` (s) from every event time (s)."""
    t = np.asarray(t)
    keep = np.ones(len(t), dtype=bool)
    for te in events:
        keep &= np.abs(t - te) > window
    return keep
