"""The NLP's solution vector, parsed into named, typed pieces (so callers never slice x)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rover_opt.design.speed import SpeedProfile

if TYPE_CHECKING:
    from rover_opt.design.nlp.node import NodeLayout
    from rover_opt.design.nlp.space import DesignSpace
    from rover_opt.rover.dynamics import RoverModel


@dataclass(frozen=True)
class DesignSolution:
    """A point of the design NLP.

    Attributes
    ----------
    theta : ndarray
        All parameters, in the description's order (node 0's copy of the design).
    design : dict
        The same by name.
    xs : ndarray (n,)
        Reference wheel contact abscissas of the nodes, m.
    C : ndarray (n, nc)
        Coordinates at the nodes, the reference abscissa included.
    tau : ndarray (n, nw)
        Planar wheel torques, N·m.
    tau_phys : ndarray (n, nw)
        The same per physical wheel (τ_j/n_j), N·m.
    T_peak : float
        The peak-torque epigraph variable, N·m per physical wheel.
    cg_line : ndarray (2, 2)
        Start and end points of the CG line of the straightness objective (node 0's copy), m.
    consensus_gap : float
        The largest difference between two nodes' copies of the scaled design (0 at a
        solution).
    profile : SpeedProfile
        u² and d(u²)/ds at the nodes (constant at the study's speed unless the profile is
        free).
    """

    theta: np.ndarray
    design: dict[str, float]
    xs: np.ndarray
    C: np.ndarray
    tau: np.ndarray
    tau_phys: np.ndarray
    T_peak: float
    cg_line: np.ndarray
    consensus_gap: float
    profile: SpeedProfile

    @property
    def u(self) -> np.ndarray:
        """Speed at the nodes, m/s."""
        return np.sqrt(np.maximum(self.profile.b, 0.0))

    @property
    def peak_torque(self) -> float:
        """max |τ_j|/n_j over nodes and wheels, from the torques themselves (N·m)."""
        return float(np.abs(self.tau_phys).max())


def parse_solution(x: np.ndarray, model: RoverModel, space: DesignSpace, layout: NodeLayout,
                   xs: np.ndarray, speed: float) -> DesignSolution:
    """Split the decision vector [x_0 … x_{n−1}, T_peak] (see :mod:`.node`); ``speed`` (m/s)
    is the constant speed of a layout without a free profile."""
    n, L = len(xs), layout
    X = np.asarray(x, dtype=float)[: n * layout.size].reshape(n, layout.size)
    d = X[:, L["d"]]
    theta = space.theta_numeric(d[0])
    C = np.insert(X[:, L["cp"]], model.kin.ref, xs, axis=1)
    tau = X[:, L["tau"]]
    ab = np.vstack([X[0, L["a"]], X[0, L["b"]]])
    gap = float(np.abs(d - d[0]).max()) if d.size else 0.0
    xs = np.asarray(xs, float)
    prof = (SpeedProfile(xs, X[:, L["u2"]].ravel(), X[:, L["du2"]].ravel()) if layout.free_speed
            else SpeedProfile.constant(xs, speed))
    return DesignSolution(theta, space.design(theta), xs, C, tau, tau / model.counts,
                          float(x[-1]), ab, gap, prof)
