"""Ipopt as the design NLPs run it: the options, one solve with Ctrl-C honoured, and the
per-iteration callback that reports progress (shared by :mod:`.problem` and :mod:`.course`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.util import interrupted, quiet_stdout, raise_if_interrupted, sigint_flag

#: Ipopt options beyond tolerance and iteration limit. MUMPS's permuting scaling (MC64, its
#: default 7) and its own row/column scaling (default 77) cost more than they saved on these
#: KKT systems (the NLP's rows are scaled by construction): without them the energy study
#: takes 33 iterations instead of 39 and its linear algebra about half the time. The AMD
#: ordering (0) instead of MUMPS's automatic choice factorizes the per-node blocks 20–40 %
#: faster on every shipped study, with the same iterates or fewer
#: (benchmarks/bench_nlp.py, docs/model.md §15.5).
IPOPT_OPTIONS: dict[str, Any] = {"ipopt.mu_strategy": "adaptive", "ipopt.acceptable_iter": 0,
                                 "ipopt.mumps_permuting_scaling": 0, "ipopt.mumps_scaling": 0,
                                 "ipopt.mumps_pivot_order": 0}

#: ∇f from the nodes' own objective gradients instead of CasADi's AD of the whole f.
SUPPLY_GRAD_F = True

#: ``monitor(iteration, objective, constraint_violation) -> None``, called every Ipopt iteration.
Monitor = Callable[[int, float, float], None]


def run_ipopt(S: ca.Function, callback: IterationCallback | None, monitor: Monitor | None,
              x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray,
              lbg: np.ndarray, ubg: np.ndarray) -> tuple[dict, str, dict[str, Any]]:
    """One Ipopt solve: ``(solution, return status, {iterations, solve_seconds,
    return_status})``; Ctrl-C raises KeyboardInterrupt (Ipopt turns it into a status)."""
    if callback is not None:
        callback.start(monitor, lbg, ubg)
    t0 = time.perf_counter()
    with sigint_flag(), quiet_stdout():
        sol = S(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    raise_if_interrupted()
    st = S.stats()
    status = st.get("return_status", "unknown")
    return sol, status, {"iterations": int(st.get("iter_count", -1)),
                         "solve_seconds": time.perf_counter() - t0, "return_status": status}


class IterationCallback(ca.Callback):
    """Ipopt's per-iteration hook: reports progress and stops the solve on Ctrl-C."""

    def __init__(self, nx: int, ng: int):
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.monitor: Monitor | None = None
        self.iteration = 0
        self.construct("iteration", {})

    def start(self, monitor: Monitor, lbg: np.ndarray, ubg: np.ndarray) -> None:
        self.monitor, self.lbg, self.ubg, self.iteration = monitor, lbg, ubg, 0

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list) -> list:
        if interrupted():
            return [1]  # User_Requested_Stop; solve() then raises KeyboardInterrupt
        g = np.asarray(arg[ca.nlpsol_out().index("g")]).ravel()
        viol = float(max(np.max(self.lbg - g, initial=0.0), np.max(g - self.ubg, initial=0.0)))
        if self.monitor is not None:
            self.monitor(self.iteration, float(arg[ca.nlpsol_out().index("f")]), viol)
        self.iteration += 1
        return [0]
