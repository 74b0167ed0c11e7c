"""μ_req at every state of a route at once (docs/model.md §11.3): the per-state method of
:class:`~rover_opt.analysis.friction.FrictionSolver`, its LPs batched.

Each step of the Dinkelbach-type method is one mapped qpOASES call over all states still
iterating, with the data of every state built by numpy at once: the same LPs, the same solver
options and the same stopping rules as the per-state path, without ~1 ms of Python per state.
States that stop drop out; the batch is padded to a multiple of 16 (copies of one state), so
a route needs a few mapped functions, built once per wheel count and size. Where a mapped call
fails (any of its LPs), each half is tried again, down to 16 LPs, which go through the per-state
solver and its HiGHS fallback one by one (raising the same error where both fail).
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import casadi as ca
import numpy as np

from rover_opt.core.errors import SolverError
from rover_opt.core.util import quiet_stderr, quiet_stdout, raise_if_interrupted
from rover_opt.rover.dynamics import RouteTerms
from rover_opt.rover.traction import motor_limits


class FrictionSolver(Protocol):
    """What the batch needs of :class:`rover_opt.analysis.friction.FrictionSolver`."""

    nw: int
    N_min: float
    n: np.ndarray
    motors: Any

    def solve_lp(self, kind: str, args: dict) -> np.ndarray: ...


_LP_TOL = 1e-10
#: The largest ratio of a first iterate the Dinkelbach steps start from (its LP rows keep f to
#: rounding up to λ ≈ 1e8; at 1e15 they do not); above it trial λ = START_RATIO, ×10, …, and
#: where it is infinite λ = 10, ×10, …, until some τ beats one (none up to 1e6: infinite).
START_RATIO = 1e3
_MAPS: dict[tuple[str, int, int], ca.Function] = {}


def _shape(kind: str, nw: int) -> tuple[int, int]:
    return {"phase1": (1 + nw, 2 * nw + 2), "step": (1 + 3 * nw, nw + 1)}[kind]


def _mapped(kind: str, nw: int, n: int) -> ca.Function:
    key = (kind, nw, n)
    if key not in _MAPS:
        base = (kind, nw, 1)
        if base not in _MAPS:
            with quiet_stdout():
                _MAPS[base] = ca.conic(f"mu_{kind}_batch", "qpoases",
                                       {"a": ca.Sparsity.dense(*_shape(kind, nw))},
                                       {"printLevel": "none", "error_on_fail": True})
        # Two threads where the batch is large enough to pay for them (the machines this
        # runs on have two cores or more; each thread keeps its own solver memory).
        _MAPS[key] = _MAPS[base].map(n, "thread", 2) if n >= 64 else _MAPS[base].map(n)
    return _MAPS[key]


def _scale_rows(A: np.ndarray, lba: np.ndarray, uba: np.ndarray, keep: int | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Divide each row of the LPs ``A`` (n, rows, cols) and its bounds by the row's largest
    entry (rows of eq. 54 and of the forces differ by orders of magnitude near a wall); row
    ``keep`` stays as it is (its slack columns are priced in its own units)."""
    s = np.abs(A).max(axis=2)
    s[s == 0] = 1.0
    if keep is not None:
        s[:, keep] = 1.0
    return A / s[:, :, None], lba / s, uba / s


def phase1_lps(N_min: float, b: np.ndarray, lim: np.ndarray, E: np.ndarray, N0: np.ndarray,
               Nt: np.ndarray) -> dict[str, np.ndarray]:
    """The phase-1 LPs of n states (a = (n, rows, cols), the rest (n, ·)), rows scaled:
    x = [τ, e+, e−, s_N], min e+ + e− + Σ s_N (N), zero where eq. 54 and the floor hold."""
    m, nw = E.shape
    A = np.zeros((m, 1 + nw, 2 * nw + 2))
    A[:, 0, :nw] = E
    A[:, 0, nw:nw + 2] = [1.0, -1.0]
    A[:, 1:, :nw] = Nt
    A[:, 1:, nw + 2:] = np.eye(nw)
    lba = np.concatenate([b[:, None], N_min - N0], axis=1)
    uba = np.concatenate([b[:, None], np.full((m, nw), np.inf)], axis=1)
    A, lba, uba = _scale_rows(A, lba, uba, keep=0)
    return {"a": A, "g": np.tile(np.r_[np.zeros(nw), np.ones(nw + 2)], (m, 1)),
            "lba": lba, "uba": uba, "lbx": np.concatenate([-lim, np.zeros((m, nw + 2))], axis=1),
            "ubx": np.concatenate([lim, np.full((m, nw + 2), np.inf)], axis=1)}


def step_lps(N_min: float, lam: np.ndarray, d: np.ndarray, slack: np.ndarray, b: np.ndarray,
             lim: np.ndarray, E: np.ndarray, N0: np.ndarray, f0: np.ndarray, Nt: np.ndarray,
             ft: np.ndarray) -> dict[str, np.ndarray]:
    """The Dinkelbach step LPs of n states at ``lam`` (n,), rows scaled: x = [τ, z],
    min z s.t. ±f_j − λ·N_j ≤ z·d_j, the floor and eq. 54, both to ``slack`` (phase 1 met
    them to that: so may this LP, else it can be infeasible by a rounding)."""
    k, nw = E.shape
    lam3, lc, s = lam[:, None, None], lam[:, None], slack[:, None]
    A = np.zeros((k, 1 + 3 * nw, nw + 1))
    A[:, 0, :nw] = E
    A[:, 1:1 + nw, :nw] = Nt
    A[:, 1 + nw:1 + 2 * nw, :nw] = ft - lam3 * Nt
    A[:, 1 + nw:1 + 2 * nw, nw] = -d
    A[:, 1 + 2 * nw:, :nw] = -ft - lam3 * Nt
    A[:, 1 + 2 * nw:, nw] = -d
    lba = np.concatenate([b[:, None] - s, N_min - N0 - s, np.full((k, 2 * nw), -np.inf)],
                         axis=1)
    uba = np.concatenate([b[:, None] + s, np.full((k, nw), np.inf), -(f0 - lc * N0),
                          f0 + lc * N0], axis=1)
    A, lba, uba = _scale_rows(A, lba, uba)
    return {"a": A, "g": np.tile(np.r_[np.zeros(nw), 1.0], (k, 1)), "lba": lba, "uba": uba,
            "lbx": np.concatenate([-lim, np.full((k, 1), -1e9)], axis=1),
            "ubx": np.concatenate([lim, np.full((k, 1), 1e9)], axis=1)}


def _solve(solver: FrictionSolver, kind: str, lps: dict[str, np.ndarray]) -> np.ndarray:
    """x (n, cols) of the stacked LPs: one mapped call; where it fails (any of its LPs), each
    half again, down to 16 LPs, which go state by state (qpOASES, then HiGHS)."""
    n, nr, nc = lps["a"].shape
    size = -(-n // 16) * 16
    pad = np.r_[np.arange(n), np.zeros(size - n, dtype=int)]
    args = {k: v[pad].T for k, v in lps.items() if k != "a"}
    args["a"] = lps["a"][pad].transpose(1, 0, 2).reshape(nr, size * nc)
    try:
        with quiet_stdout(), quiet_stderr():
            x = np.asarray(_mapped(kind, solver.nw, size)(**args)["x"]).T[:n]
    except RuntimeError:  # error_on_fail: some LP failed
        raise_if_interrupted()
        if n <= 16:  # the per-state solver, which falls back to HiGHS and raises if both fail
            x = np.array([solver.solve_lp(kind, {k: v[i] for k, v in lps.items()})
                          for i in range(n)])
        else:
            h = n // 2
            x = np.vstack([_solve(solver, kind, {k: v[sl] for k, v in lps.items()})
                           for sl in (slice(0, h), slice(h, n))])
    raise_if_interrupted()  # CasADi turns a Ctrl-C inside the solver into a failure
    return x


def _ratio(N_min: float, tau: np.ndarray, N0: np.ndarray, f0: np.ndarray, Nt: np.ndarray,
           ft: np.ndarray, tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`FrictionSolver._ratio` for a stack: (max_j |f_j|/N_j per state, N)."""
    N = N0 + np.einsum("nij,nj->ni", Nt, tau)
    f = f0 + np.einsum("nij,nj->ni", ft, tau)
    t = tol[:, None]
    bad = np.any(N < N_min - t, axis=1) | np.any((N <= 0) & (np.abs(f) > t), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(N > 0, np.abs(f) / np.where(N > 0, N, 1.0), 0.0)
    return np.where(bad, math.inf, r.max(axis=1)), N


def route_data(solver: FrictionSolver, T: RouteTerms, u: np.ndarray, udot: np.ndarray
               ) -> tuple[np.ndarray, ...]:
    """What the LPs of every state are built of: E, the motor limits, the drive b of eq. 54,
    N0, f0 (N at these speeds) and the maps Nt, ft."""
    E = np.asarray(T.E, float)
    lim = motor_limits(solver.n, solver.motors, T, u[:, None])
    b = T.required_drive(u, udot)
    N0 = T.Nx0 + T.Nx2 * u[:, None] ** 2
    f0 = T.fx0 + T.fx2 * u[:, None] ** 2
    return E, lim, b, N0, f0, np.asarray(T.Ntau), np.asarray(T.ftau)


def finite_and_driven(E: np.ndarray, lim: np.ndarray, b: np.ndarray, N0: np.ndarray,
                      f0: np.ndarray, Nt: np.ndarray, ft: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Per state: whether its terms are finite, and whether |b| ≤ Σ|E_j|·τ_max,j (all motors
    at their limits give the drive; beside a wall at speed b can be 1e30: no LP should see
    that)."""
    n = len(b)
    data = np.concatenate([b[:, None], N0, f0, Nt.reshape(n, -1), ft.reshape(n, -1), E], axis=1)
    within = np.abs(b) <= np.sum(np.abs(E) * lim, axis=1) * (1 + 1e-9)
    return np.all(np.isfinite(data), axis=1), within


def route_needs(solver: FrictionSolver, T: RouteTerms, u: np.ndarray, udot: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """μ_req (optimal, equal) and their torques at every state of ``T`` moving at ``u`` (m/s)
    with accelerations ``udot`` (m/s²), one per state: :meth:`FrictionSolver.at` state by
    state, batched.

    Returns
    -------
    optimal, equal : ndarray (n,)
    tau_optimal, tau_equal : ndarray (n, nw)
        N·m.
    """
    n, nw, Nmin = len(T), solver.nw, solver.N_min
    E, lim, b, N0, f0, Nt, ft = route_data(solver, T, u, udot)
    zero = np.zeros(n)
    # Equal torques τ_j = n_j·s (FrictionSolver._equal).
    den = E @ solver.n
    with np.errstate(divide="ignore", invalid="ignore"):
        tau_eq = solver.n * np.where(den != 0, b / np.where(den != 0, den, 1.0), np.nan)[:, None]
        ok = np.all(np.isfinite(tau_eq), axis=1) & np.all(np.abs(tau_eq) <= lim * (1 + 1e-12),
                                                          axis=1)
    mu_eq = np.where(ok, _ratio(Nmin, np.nan_to_num(tau_eq), N0, f0, Nt, ft, zero)[0],
                     math.inf)

    mu_opt, tau_opt = np.full(n, math.inf), np.zeros((n, nw))
    finite, within = finite_and_driven(E, lim, b, N0, f0, Nt, ft)
    live = finite & within
    idx = np.flatnonzero(live)
    if len(idx):
        _optimal(solver, idx, b, lim, E, N0, f0, Nt, ft, tau_eq, mu_eq, mu_opt, tau_opt)
    better = mu_eq < mu_opt  # equal torques are among all torques: the LP missed a digit
    mu_opt[better], tau_opt[better] = mu_eq[better], tau_eq[better]
    return mu_opt, mu_eq, tau_opt, tau_eq


def _phase1(solver: FrictionSolver, b: np.ndarray, lim: np.ndarray, E: np.ndarray,
            N0: np.ndarray, Nt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Torques meeting eq. 54 and the floor, and the least violation of them (N), per state."""
    nw = solver.nw
    x = _solve(solver, "phase1", phase1_lps(solver.N_min, b, lim, E, N0, Nt))
    return x[:, :nw].copy(), np.abs(x[:, nw] - x[:, nw + 1]) + x[:, nw + 2:].sum(axis=1)


def _optimal(solver: FrictionSolver, idx: np.ndarray, b: np.ndarray, lim: np.ndarray,
             E: np.ndarray, N0: np.ndarray, f0: np.ndarray, Nt: np.ndarray, ft: np.ndarray,
             tau_eq: np.ndarray, mu_eq: np.ndarray, mu_out: np.ndarray, tau_out: np.ndarray
             ) -> None:
    """FrictionSolver._optimal at the states ``idx``, written into ``mu_out``/``tau_out``."""
    nw, Nmin, m = solver.nw, solver.N_min, len(idx)
    b, lim, E, N0, f0, Nt, ft = b[idx], lim[idx], E[idx], N0[idx], f0[idx], Nt[idx], ft[idx]
    scale = np.maximum(1.0, np.abs(N0).max(axis=1))
    # Where equal torques meet the floor and the motors they are the start; elsewhere phase 1.
    tau, viol = np.where(np.isfinite(mu_eq[idx])[:, None], tau_eq[idx], 0.0), np.zeros(m)
    p1 = np.flatnonzero(~np.isfinite(mu_eq[idx]))
    if len(p1):
        tau[p1], viol[p1] = _phase1(solver, b[p1], lim[p1], E[p1], N0[p1], Nt[p1])
    feasible = viol <= 1e-7 * scale
    tau_out[idx] = tau
    slack = viol + 1e-9 * scale
    hi, N = _ratio(Nmin, tau, N0, f0, Nt, ft, 2 * slack)
    found = hi <= START_RATIO  # as FrictionSolver._optimal
    hi[~found] = np.where(np.isfinite(hi[~found]), START_RATIO, 10.0)
    act = np.flatnonzero(feasible)
    for _ in range(200):
        if not len(act):
            return
        lam = hi[act] * (1 - 1e-7)
        d = np.maximum(N[act], 1e-3 * scale[act, None])
        Nt_a, ft_a = Nt[act], ft[act]
        x = _solve(solver, "step", step_lps(Nmin, lam, d, slack[act], b[act], lim[act],
                                            E[act], N0[act], f0[act], Nt_a, ft_a))
        new, Nn = _ratio(Nmin, x[:, :nw], N0[act], f0[act], Nt_a, ft_a, 2 * slack[act])
        stop = (x[:, nw] >= -_LP_TOL) | ~(new < lam)
        done = stop & found[act]
        give_up = stop & ~found[act] & (hi[act] >= 1e6)
        mu_out[idx[act[done]]] = hi[act[done]]
        tau_out[idx[act[done | give_up]]] = tau[act[done | give_up]]
        grow = act[stop & ~done & ~give_up]
        hi[grow] *= 10.0
        go = ~stop
        step = act[go]
        hi[step], tau[step], N[step], found[step] = new[go], x[go, :nw], Nn[go], True
        act = act[~(done | give_up)]
    raise SolverError("μ_req did not converge in 200 LP steps")


__all__ = ["finite_and_driven", "phase1_lps", "route_data", "route_needs", "step_lps"]
