"""Traction control (paper eqs. 67–69, docs/model.md §7): pick wheel torques by a QP.

minimize   c·Σ_j τ_j²/n_j                        (lost copper power, eq. 69)
subject to E·τ = M·u̇ + N·u² + g·W + kK           (eq. 54 at the wanted u̇)
           N_j(τ) ≥ N_min,  |f_j(τ)| ≤ μ·N_j(τ)   (eq. 67)
           |τ_j| ≤ n_j·τ_stall·(1 − |ω_j|/ω0)     (eq. 68, ω_j = E_j·u)

Every soft row carries a non-negative slack with an exact L1 penalty, so the QP always has a
solution: zero slacks mean feasible; otherwise the slacks say which wheel hits which limit
(lift-off, slip, or motor torque) and by how much. No torque being feasible is a result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .dynamics import RoverModel, Terms
from .errors import SolverError
from .mechanism import Motors
from .util import quiet_stdout

PENALTY = 1e4      # W per N of violated constraint; far above any multiplier of the true QP
SLACK_TOL = 1e-6   # N or N·m


@dataclass(frozen=True)
class Violation:
    """One violated limit: ``kind`` is 'lift-off', 'slip' or 'motor'; ``amount`` in N (N·m for
    motor)."""

    wheel: str
    kind: str
    amount: float


@dataclass(frozen=True)
class TractionResult:
    """Torques chosen at one state and what they give.

    Attributes
    ----------
    feasible : bool
        All limits met with the wanted acceleration.
    tau : ndarray
        Planar wheel torques, N·m (the least-violation compromise when infeasible).
    N, f : ndarray
        Normal and friction forces, N.
    friction_use : ndarray
        f_j/(μ·N_j) (inf where N_j ≤ 0).
    power : float
        Lost power c·Σ τ_j²/n_j, W.
    violations : tuple of Violation
    """

    feasible: bool
    tau: np.ndarray
    N: np.ndarray
    f: np.ndarray
    friction_use: np.ndarray
    power: float
    violations: tuple[Violation, ...] = field(default=())


class TractionController:
    """Builds the QP once for a model and solves it state by state.

    Parameters
    ----------
    model : RoverModel
    mu, N_min : float, optional
        Override the description's friction coefficient and least normal force.
    objective : {'loss', 'peak'}
        'loss': eq. 69's copper loss (the paper's traction control). 'peak': the least peak
        torque per physical wheel, max_j |τ_j|/n_j (ties broken toward low loss); the design
        study uses it to measure a design's peak torque state by state.
    """

    def __init__(self, model: RoverModel, mu: float | None = None, N_min: float | None = None,
                 objective: str = "loss"):
        if objective not in ("loss", "peak"):
            raise ValueError(f"objective must be 'loss' or 'peak', got {objective!r}")
        self.objective = objective
        R = model.rover
        self.model = model
        self.mu = R.ground.mu if mu is None else mu
        self.N_min = R.ground.N_min if N_min is None else N_min
        self.n = model.counts
        self.names = R.wheel_names
        self.c_loss = R.motors.loss_coefficient
        nw = model.nw
        peak = objective == "peak"
        self.nx = nw + 3 * nw + 2 + peak
        self.nrow = 1 + 3 * nw + 2 * nw * peak
        H = np.zeros((self.nx, self.nx))
        H[np.arange(nw), np.arange(nw)] = 2 * self.c_loss / self.n * (1e-6 if peak else 1.0)
        self.H = H
        self.g = np.concatenate([np.zeros(nw), PENALTY * np.ones(3 * nw + 2), [1.0] * peak])
        with quiet_stdout():
            self.solver = self._build()

    def _build(self) -> ca.Function:
        return ca.conic("traction", "qpoases",
                        {"h": ca.Sparsity.dense(self.nx, self.nx),
                         "a": ca.Sparsity.dense(self.nrow, self.nx)},
                        {"printLevel": "none", "error_on_fail": False})

    def torque_limits(self, t: Terms, u: float) -> np.ndarray:
        """Motor limits n_j·τ_stall·max(0, 1 − |E_j·u|/ω0), N·m."""
        return motor_limits(self.n, self.model.rover.motors, t, u)

    def assess(self, t: Terms, u: float, tau: np.ndarray) -> TractionResult:
        """Ground forces (u̇ from eq. 54) and the limits these torques violate."""
        tau = np.asarray(tau, dtype=float)
        N, f = t.ground_forces(u, tau)
        viol = []
        lim = self.torque_limits(t, u)
        for j, name in enumerate(self.names):
            if N[j] < self.N_min - SLACK_TOL:
                viol.append(Violation(name, "lift-off", float(self.N_min - N[j])))
            elif abs(f[j]) > self.mu * N[j] + SLACK_TOL:
                viol.append(Violation(name, "slip", float(abs(f[j]) - self.mu * N[j])))
            if abs(tau[j]) > lim[j] + SLACK_TOL:
                viol.append(Violation(name, "motor", float(abs(tau[j]) - lim[j])))
        return TractionResult(not viol, tau, N, f, _use(f, N, self.mu), self.power(tau),
                              tuple(viol))

    def power(self, tau: np.ndarray) -> float:
        """Lost power c·Σ τ_j²/n_j, W."""
        return float(self.c_loss * np.sum(np.asarray(tau) ** 2 / self.n))

    def equal(self, t: Terms, u: float, udot: float = 0.0) -> TractionResult:
        """Equal torque on every physical wheel (τ_j = n_j·s) giving the wanted u̇."""
        den = float(np.dot(self.n, t.E))
        if den == 0:  # no torque moves the rover here: equal torques cannot give this u̇
            tau = np.zeros(len(self.n))
            res = self.assess(t, u, tau)
            return TractionResult(False, tau, res.N, res.f, res.friction_use, 0.0,
                                  res.violations + (Violation(self.names[0], "motor", math.inf),))
        s = t.required_drive(u, udot) / den
        return self.assess(t, u, self.n * s)

    def solve(self, t: Terms, u: float, udot: float = 0.0) -> TractionResult:
        """Least-loss torques meeting every limit, or the least-violation ones with a report."""
        nw, mu = self.model.nw, self.mu
        N0 = t.Nx0 + t.Nx2 * u**2
        f0 = t.fx0 + t.fx2 * u**2
        Nt, ft = np.atleast_2d(t.Ntau), np.atleast_2d(t.ftau)
        A = np.zeros((self.nrow, self.nx))
        lba, uba = np.zeros(self.nrow), np.full(self.nrow, np.inf)
        b = t.required_drive(u, udot)
        A[0, :nw] = t.E
        A[0, nw:nw + 2] = [1.0, -1.0]
        lba[0] = uba[0] = b
        sl = nw + 2
        rows = [(Nt, self.N_min - N0), (mu * Nt - ft, f0 - mu * N0), (mu * Nt + ft, -f0 - mu * N0)]
        for k, (Ak, lo) in enumerate(rows):
            r0 = 1 + k * nw
            A[r0:r0 + nw, :nw] = Ak
            A[r0:r0 + nw, sl + k * nw: sl + (k + 1) * nw] = np.eye(nw)
            lba[r0:r0 + nw] = lo
        lim = self.torque_limits(t, u)
        lbx = np.concatenate([-lim, np.zeros(3 * nw + 2)])
        ubx = np.concatenate([lim, np.full(3 * nw + 2, np.inf)])
        if self.objective == "peak":
            # Epigraph: ±τ_j/n_j − T ≤ 0.
            r0 = 1 + 3 * nw
            for k, sgn in enumerate((1.0, -1.0)):
                rr = slice(r0 + k * nw, r0 + (k + 1) * nw)
                A[rr, :nw] = sgn * np.diag(1 / self.n)
                A[rr, -1] = -1.0
                lba[rr], uba[rr] = -np.inf, 0.0
            lbx, ubx = np.append(lbx, 0.0), np.append(ubx, np.inf)
        sol = self.solver(h=self.H, g=self.g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        if not self.solver.stats()["success"]:
            # qpOASES failed on a well-posed, always-feasible QP: say so instead of guessing.
            raise SolverError(f"traction QP solver failed: {self.solver.stats()['return_status']}")
        x = np.asarray(sol["x"]).ravel()
        tau = x[:nw]
        res = self.assess(t, u, tau)
        if abs(x[nw] - x[nw + 1]) > SLACK_TOL:
            # The equation of motion could not be met: torques are at their motor limits.
            viol = list(res.violations)
            for j, name in enumerate(self.names):
                if abs(abs(tau[j]) - lim[j]) < 1e-6 and not any(
                        v.wheel == name and v.kind == "motor" for v in viol):
                    viol.append(Violation(name, "motor", float(abs(x[nw] - x[nw + 1]))))
            res = TractionResult(False, tau, res.N, res.f, res.friction_use, res.power,
                                 tuple(viol))
        return res


def motor_limits(counts: np.ndarray, motors: Motors, t: Terms, u: float) -> np.ndarray:
    """The torque–speed limits n_j·τ_stall·max(0, 1 − |ω_j|/ω0) with ω_j = E_j·u, N·m
    (eq. 68): what every torque allocation of the re-runs may use."""
    return counts * motors.stall_torque * np.maximum(0.0, 1 - np.abs(t.E * u)
                                                     / motors.no_load_speed)


def _use(f: np.ndarray, N: np.ndarray, mu: float) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(N > 0, f / (mu * np.where(N > 0, N, 1.0)), np.inf)


def describe(violations: tuple[Violation, ...]) -> str:
    """'w4 lift-off 3.2 N; w2 slip 0.4 N' for reports."""
    unit = {"motor": "N·m"}
    return "; ".join(f"{v.wheel} {v.kind} {v.amount:.3g} {unit.get(v.kind, 'N')}"
                     for v in violations)


__all__ = ["TractionController", "TractionResult", "Violation", "describe"]
