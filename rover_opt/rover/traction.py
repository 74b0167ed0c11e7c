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

from rover_opt.core.compiled import kernels_on
from rover_opt.core.errors import SolverError
from rover_opt.core.util import quiet_stdout
from rover_opt.rover.description import Motors
from rover_opt.rover.dynamics import RouteTerms, RoverModel, Terms

PENALTY = 1e4      # W per N of violated constraint; far above any multiplier of the true QP
SLACK_TOL = 1e-6   # N or N·m


@dataclass(frozen=True)
class Violation:
    """One violated limit: ``kind`` is 'lift-off', 'slip' or 'motor' (the status bits of the
    C controller); ``amount`` in N (N·m for motor). ``drive_short``: a motor at its limit
    where eq. 54 could not be met, ``amount`` then the drive missing (N)."""

    wheel: str
    kind: str
    amount: float
    drive_short: bool = False
    #: For 'lift-off' below a floor N_min > 0: whether the wheel is still loaded (N ≥ 0).
    loaded: bool = False

    @property
    def label(self) -> str:
        """What a reader is told: 'below N_min' for a loaded wheel under the floor, 'motor at
        its limit, drive short' for a saturated motor, else the kind."""
        if self.drive_short:
            return "motor at its limit, drive short"
        return "below N_min" if self.loaded else self.kind

    @property
    def unit(self) -> str:
        return "N·m" if self.kind == "motor" and not self.drive_short else "N"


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


@dataclass
class RouteTraction:
    """:class:`TractionResult` at many states: the same fields with the state as first axis
    (feasible (n,), tau, N, f, friction_use (n, nw), power (n,), violations: one tuple per
    state)."""

    feasible: np.ndarray
    tau: np.ndarray
    N: np.ndarray
    f: np.ndarray
    friction_use: np.ndarray
    power: np.ndarray
    violations: list[tuple[Violation, ...]]

    def __len__(self) -> int:
        return len(self.feasible)

    def at(self, i: int) -> TractionResult:
        """The result at state ``i``."""
        return TractionResult(bool(self.feasible[i]), self.tau[i], self.N[i], self.f[i],
                              self.friction_use[i], float(self.power[i]), self.violations[i])

    @classmethod
    def of(cls, results: list[TractionResult]) -> RouteTraction:
        """Stack per-state results."""
        if not results:
            raise ValueError("no states")
        return cls(np.array([r.feasible for r in results], dtype=bool),
                   np.array([r.tau for r in results]), np.array([r.N for r in results]),
                   np.array([r.f for r in results]),
                   np.array([r.friction_use for r in results]),
                   np.array([r.power for r in results]), [r.violations for r in results])

    @classmethod
    def concat(cls, parts: list[RouteTraction]) -> RouteTraction:
        """Join results of consecutive chunks of states."""
        if len(parts) == 1:
            return parts[0]
        return cls(*(np.concatenate([getattr(p, k) for p in parts])
                     for k in ("feasible", "tau", "N", "f", "friction_use", "power")),
                   [v for p in parts for v in p.violations])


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
        viol = self._violations(N, f, tau, self.torque_limits(t, u))
        return TractionResult(not viol, tau, N, f, _use(f, N, self.mu), self.power(tau),
                              tuple(viol))

    def _violations(self, N: np.ndarray, f: np.ndarray, tau: np.ndarray, lim: np.ndarray,
                    drive_gap: float | None = None) -> list[Violation]:
        """The limits broken at one state, wheel by wheel; with ``drive_gap`` (the QP's unmet
        part of eq. 54, N) a wheel at its motor limit is named too."""
        viol = []
        for j, name in enumerate(self.names):
            if N[j] < self.N_min - SLACK_TOL:
                viol.append(Violation(name, "lift-off", float(self.N_min - N[j]),
                                      loaded=bool(N[j] >= 0)))
            elif abs(f[j]) > self.mu * N[j] + SLACK_TOL:
                viol.append(Violation(name, "slip", float(abs(f[j]) - self.mu * N[j])))
            if abs(tau[j]) > lim[j] + SLACK_TOL:
                viol.append(Violation(name, "motor", float(abs(tau[j]) - lim[j])))
        if drive_gap is not None:
            # The equation of motion could not be met: torques are at their motor limits.
            for j, name in enumerate(self.names):
                if abs(abs(tau[j]) - lim[j]) < 1e-6 and not any(
                        v.wheel == name and v.kind == "motor" for v in viol):
                    viol.append(Violation(name, "motor", float(drive_gap), drive_short=True))
        return viol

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
        N, f = t.ground_forces(u, tau)
        gap = abs(x[nw] - x[nw + 1])
        viol = self._violations(N, f, tau, lim, gap if gap > SLACK_TOL else None)
        return TractionResult(not viol, tau, N, f, _use(f, N, self.mu), self.power(tau),
                              tuple(viol))

    # ---- many states at once ---------------------------------------------------------------
    def qp_data(self, T: RouteTerms, u: np.ndarray, udot: np.ndarray
                ) -> tuple[np.ndarray, ...]:
        """The QP of :meth:`solve` at every state of ``T`` (numpy, same operations as there):
        A (n, nrow, nx), lba, uba (n, nrow), lbx, ubx (n, nx) and the motor limits (n, nw)."""
        n, nw, mu = len(T), self.model.nw, self.mu
        uc = u[:, None]
        N0 = T.Nx0 + T.Nx2 * uc**2
        f0 = T.fx0 + T.fx2 * uc**2
        b = T.required_drive(u, udot)
        A = np.zeros((n, self.nrow, self.nx))
        lba, uba = np.zeros((n, self.nrow)), np.full((n, self.nrow), np.inf)
        A[:, 0, :nw] = T.E
        A[:, 0, nw:nw + 2] = [1.0, -1.0]
        lba[:, 0] = uba[:, 0] = b
        sl = nw + 2
        Nt, ft = T.Ntau, T.ftau
        rows = [(Nt, self.N_min - N0), (mu * Nt - ft, f0 - mu * N0), (mu * Nt + ft, -f0 - mu * N0)]
        for k, (Ak, lo) in enumerate(rows):
            r0 = 1 + k * nw
            A[:, r0:r0 + nw, :nw] = Ak
            A[:, r0:r0 + nw, sl + k * nw: sl + (k + 1) * nw] = np.eye(nw)
            lba[:, r0:r0 + nw] = lo
        lim = motor_limits(self.n, self.model.rover.motors, T, uc)
        free = 3 * nw + 2
        lbx = np.hstack([-lim, np.zeros((n, free))])
        ubx = np.hstack([lim, np.full((n, free), np.inf)])
        if self.objective == "peak":
            r0 = 1 + 3 * nw
            for k, sgn in enumerate((1.0, -1.0)):
                rr = slice(r0 + k * nw, r0 + (k + 1) * nw)
                A[:, rr, :nw] = sgn * np.diag(1 / self.n)
                A[:, rr, -1] = -1.0
                lba[:, rr], uba[:, rr] = -np.inf, 0.0
            lbx = np.hstack([lbx, np.zeros((n, 1))])
            ubx = np.hstack([ubx, np.full((n, 1), np.inf)])
        return A, lba, uba, lbx, ubx, lim

    def _solve_many(self, A: np.ndarray, lba: np.ndarray, uba: np.ndarray, lbx: np.ndarray,
                    ubx: np.ndarray) -> np.ndarray | None:
        """x (n, nx) of the QPs in one mapped qpOASES call (the per-state solver's options, so
        the same iterates), or None if any of them failed."""
        n = len(A)
        maps = self.__dict__.setdefault("_maps", {})
        if n not in maps:
            with quiet_stdout():
                one = ca.conic("traction_batch", "qpoases",
                               {"h": ca.Sparsity.dense(self.nx, self.nx),
                                "a": ca.Sparsity.dense(self.nrow, self.nx)},
                               {"printLevel": "none", "error_on_fail": True})
                maps[n] = one.map(n)
        try:
            with quiet_stdout():
                sol = maps[n](h=self.H, g=self.g,
                              a=A.transpose(1, 0, 2).reshape(self.nrow, n * self.nx),
                              lba=lba.T, uba=uba.T, lbx=lbx.T, ubx=ubx.T)
        except RuntimeError:  # error_on_fail: some state's QP failed
            return None
        return np.asarray(sol["x"]).T

    def solve_route(self, T: RouteTerms, u: float | np.ndarray, udot: float | np.ndarray = 0.0,
                    chunk: int | None = None, stop_at_infeasible: bool = False
                    ) -> RouteTraction:
        """:meth:`solve` at every state of ``T`` (speeds ``u``, accelerations ``udot``: scalars
        or one per state), the QPs batched: their data built with numpy at once and solved by
        one mapped qpOASES call per ``chunk`` of states (default all). The results are those
        of :meth:`solve` state by state (same QP data and solver; the ground forces rounded
        differently, ≲1e-12 N); where a QP fails, the states go through :meth:`solve`, which
        raises the same :class:`SolverError`.

        ``stop_at_infeasible``: stop after the first chunk with an infeasible state (the
        result then covers only the states solved). Under ``use_kernels(False)`` this is the
        per-state loop of :meth:`solve`.
        """
        n = len(T)
        u = np.broadcast_to(np.asarray(u, dtype=float), (n,)).copy()
        udot = np.broadcast_to(np.asarray(udot, dtype=float), (n,)).copy()
        if not kernels_on():
            res = []
            for i in range(n):
                res.append(self.solve(T.at(i), float(u[i]), float(udot[i])))
                if stop_at_infeasible and not res[-1].feasible:
                    break
            return RouteTraction.of(res)
        step = n if chunk is None else max(1, int(chunk))
        parts = []
        for lo in range(0, n, step):
            part = self._solve_chunk(T.slice(lo, min(n, lo + step)), u[lo:lo + step],
                                     udot[lo:lo + step])
            parts.append(part)
            if stop_at_infeasible and not part.feasible.all():
                break
        return RouteTraction.concat(parts)

    def _solve_chunk(self, T: RouteTerms, u: np.ndarray, udot: np.ndarray) -> RouteTraction:
        nw = self.model.nw
        A, lba, uba, lbx, ubx, lim = self.qp_data(T, u, udot)
        x = self._solve_many(A, lba, uba, lbx, ubx)
        if x is None:  # let the per-state path say which state failed, and how
            return RouteTraction.of([self.solve(T.at(i), float(u[i]), float(udot[i]))
                                     for i in range(len(T))])
        tau = x[:, :nw].copy()
        gap = np.abs(x[:, nw] - x[:, nw + 1])
        return self._route_result(T, u, tau, lim, gap)

    def _route_result(self, T: RouteTerms, u: np.ndarray, tau: np.ndarray, lim: np.ndarray,
                      gap: np.ndarray | None) -> RouteTraction:
        """Ground forces, limits and power at every state for torques ``tau`` (n, nw): the
        checks of :meth:`assess`, vectorized; the violation lists are built by the per-state
        code only where a limit is broken."""
        uc = u[:, None]
        N = T.Nx0 + T.Nx2 * uc**2 + np.einsum("nij,nj->ni", T.Ntau, tau)
        f = T.fx0 + T.fx2 * uc**2 + np.einsum("nij,nj->ni", T.ftau, tau)
        lift = N < self.N_min - SLACK_TOL
        slip = ~lift & (np.abs(f) > self.mu * N + SLACK_TOL)
        motor = np.abs(tau) > lim + SLACK_TOL
        drive = np.zeros(len(T), bool) if gap is None else gap > SLACK_TOL
        bad = lift.any(axis=1) | slip.any(axis=1) | motor.any(axis=1) | drive
        viol: list[tuple[Violation, ...]] = [()] * len(T)
        for i in np.flatnonzero(bad):
            viol[i] = tuple(self._violations(N[i], f[i], tau[i], lim[i],
                                             float(gap[i]) if drive[i] else None))
        feasible = np.array([not v for v in viol], dtype=bool)
        power = self.c_loss * np.sum(tau**2 / self.n, axis=1)
        return RouteTraction(feasible, tau, N, f, _use(f, N, self.mu), power, viol)

    def equal_route(self, T: RouteTerms, u: float | np.ndarray, udot: float | np.ndarray = 0.0
                    ) -> RouteTraction:
        """:meth:`equal` at every state of ``T``, vectorized (the per-state loop under
        ``use_kernels(False)``)."""
        n = len(T)
        u = np.broadcast_to(np.asarray(u, dtype=float), (n,)).copy()
        udot = np.broadcast_to(np.asarray(udot, dtype=float), (n,)).copy()
        if not kernels_on():
            return RouteTraction.of([self.equal(T.at(i), float(u[i]), float(udot[i]))
                                     for i in range(n)])
        den = T.E @ self.n
        b = T.required_drive(u, udot)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(den != 0, b / np.where(den != 0, den, 1.0), 0.0)
        tau = self.n * s[:, None]
        lim = motor_limits(self.n, self.model.rover.motors, T, u[:, None])
        out = self._route_result(T, u, tau, lim, None)
        for i in np.flatnonzero(den == 0):  # no torque moves the rover: as :meth:`equal`
            out.feasible[i] = False
            out.power[i] = 0.0
            out.violations[i] = out.violations[i] + (Violation(self.names[0], "motor",
                                                               math.inf),)
        return out


def motor_limits(counts: np.ndarray, motors: Motors, t: Terms | RouteTerms,
                 u: float | np.ndarray) -> np.ndarray:
    """The torque–speed limits n_j·τ_stall·max(0, 1 − |ω_j|/ω0) with ω_j = E_j·u, N·m
    (eq. 68): what every torque allocation of the re-runs may use. At every state of a
    route: ``t`` a RouteTerms and ``u`` (n, 1)."""
    return counts * motors.stall_torque * np.maximum(0.0, 1 - np.abs(t.E * u)
                                                     / motors.no_load_speed)


def _use(f: np.ndarray, N: np.ndarray, mu: float) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(N > 0, f / (mu * np.where(N > 0, N, 1.0)), np.inf)


def describe(violations: tuple[Violation, ...]) -> str:
    """'w4 lift-off 3.2 N; w2 slip 0.4 N; w3 below N_min 5 N' for reports."""
    return "; ".join(f"{v.wheel} {v.label} {v.amount:.3g} {v.unit}" for v in violations)


__all__ = ["RouteTraction", "TractionController", "TractionResult", "Violation", "describe"]
