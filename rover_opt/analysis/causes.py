"""Answers that name their cause (docs/model.md §11.5): which limit binds where no torques
cross a state (μ_req infinite), the stretches of a route where that happens, and how far a
route maximum may be off where a one-sided kink state could not be placed.

Where μ_req is infinite no friction helps, and the reason is one of the other limits of
eq. 68. With all torques free the phase-1 LP (:func:`~rover_opt.analysis.friction_batch.
phase1_lps`) is solved three times, each with one limit relaxed, which tells them apart:

- ``drive``: |b| > Σ|E_j|·τ_max,j: all motors at their limits do not give the drive eq. 54
  needs (the amount: how many times what they give);
- ``motor-floor`` (``motor-lift`` where N_min = 0): the floor can be met with unlimited
  motors but not with these: the wheels below it in the least violation within the motors
  (N short);
- ``floor-always``: not even unlimited motors keep every wheel at N_min, but N ≥ 0 can be
  met: the wheels below the floor (N short);
- ``lift-off-always``: no torques give every wheel a load (N ≥ 0): the wheels that lift off
  (N short);
- ``unloaded``: the limits can be met, but only with a wheel at zero load that must carry
  traction;
- ``singular``: the terms of eq. 54 are not finite (a dead point of the linkage).

Equal torques τ_j = n_j·s have one allocation, so their cause is read off it: a motor beyond
its limit, a wheel below the floor or off the ground, or no drive at all (Σ n_j·E_j = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rover_opt.analysis.friction_batch import _solve, finite_and_driven, phase1_lps, route_data
from rover_opt.rover.terms import RouteTerms

#: Binding kinds: (phrase after the wheels' names, how the amount reads; "" for none).
PHRASES = {
    "drive": ("the motors at their limits give too little drive",
              "it needs {a:.3g}× what they give"),
    "motor-floor": ("below the normal-force floor N_min unless the motors pass their limits",
                    "by up to {a:.3g} N within them"),
    "motor-lift": ("lifts off unless the motors pass their limits",
                   "short by up to {a:.3g} N within them"),
    "floor-always": ("below the normal-force floor N_min whatever the torques",
                     "by up to {a:.3g} N"),
    "lift-off-always": ("lifts off whatever the torques", "short by up to {a:.3g} N"),
    "unloaded": ("carries no load but would need traction", ""),
    "singular": ("the equation of motion has no finite terms here (a dead point)", ""),
    "no-drive": ("equal torques give no drive here (Σ n_j·E_j = 0)", ""),
    "motor-equal": ("motor past its torque limit with equal torques", "by up to {a:.3g} N·m"),
    "floor-equal": ("below the normal-force floor with equal torques", "by up to {a:.3g} N"),
    "lift-off-equal": ("lifts off with equal torques", "short by up to {a:.3g} N"),
}


@dataclass(frozen=True)
class Binding:
    """One limit that binds at a state: ``wheel`` ('all' for the rover as a whole), ``kind``
    (a key of :data:`PHRASES`) and by how much (N, N·m, or a ratio: as the phrase says)."""

    wheel: str
    kind: str
    amount: float

    def __str__(self) -> str:
        return _text([self.wheel], self.kind, self.amount)


@dataclass(frozen=True)
class Stretch:
    """Consecutive states of a route (in route order) where the same kinds of limit bind."""

    start: float
    end: float
    states: int
    causes: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        # To the micrometre: the positions are route samples, not measurements.
        return {"from_m": round(self.start, 6), "to_m": round(self.end, 6), "states": self.states,
                "causes": list(self.causes)}

    def describe(self, position: str) -> str:
        where = f"{position} = {self.start:.4f} m" if self.states == 1 else \
            f"{position} = {self.start:.4f} … {self.end:.4f} m"
        n = f"{self.states} state{'s' * (self.states != 1)}"
        return f"{where} ({n}): {'; '.join(self.causes) or 'limits broken'}"


def stretches(s: np.ndarray, per_state: list[tuple[Any, ...]]) -> list[Stretch]:
    """The stretches of a route where something binds: consecutive states where the same
    kinds of limit bind, each kind with the wheels it binds at and its largest amount over
    the stretch.

    Parameters
    ----------
    s : ndarray (n,)
        Reference positions of the states, m.
    per_state : list of tuples
        What binds at each state (empty: nothing); items with ``wheel``, ``kind`` and
        ``amount`` attributes (:class:`Binding`, or a traction controller's ``Violation``).
    """
    out: list[Stretch] = []
    i, n = 0, len(per_state)
    while i < n:
        if not per_state[i]:
            i += 1
            continue
        kinds = {_kind(b) for b in per_state[i]}
        j = i
        wheels: dict[str, list[str]] = {}
        worst: dict[str, float] = {}
        units: dict[str, str] = {}
        while j < n and per_state[j] and {_kind(b) for b in per_state[j]} == kinds:
            for b in per_state[j]:
                k = _kind(b)
                units[k] = getattr(b, "unit", "")
                ws = wheels.setdefault(k, [])
                if b.wheel not in ws:
                    ws.append(b.wheel)
                if not math.isnan(b.amount):
                    worst[k] = max(worst.get(k, -math.inf), float(b.amount))
            j += 1
        text = tuple(_text(sorted(wheels[k]), k, worst.get(k, math.nan), units[k])
                     for k in sorted(kinds))
        out.append(Stretch(float(s[i]), float(s[j - 1]), j - i, text))
        i = j
    return out


def _kind(b: Any) -> str:
    """A binding's kind, or a traction controller's Violation's label (its reading)."""
    return b.kind if isinstance(b, Binding) else getattr(b, "label", b.kind)


def _text(wheels: list[str], kind: str, amount: float, unit: str = "N") -> str:
    who = "" if wheels == ["all"] else f"{', '.join(w for w in wheels if w != 'all')} "
    if kind in PHRASES:
        phrase, how = PHRASES[kind]
        more = f" ({how.format(a=amount)})" if how and math.isfinite(amount) else ""
        return f"{who}{phrase}{more}"
    # A traction controller's Violation, in its own unit.
    return f"{who}{kind} (up to {amount:.3g} {unit})" if math.isfinite(amount) else \
        f"{who}{kind}"


def route_causes(solver: Any, T: RouteTerms, u: np.ndarray, udot: np.ndarray,
                 optimal: np.ndarray, equal: np.ndarray, names: tuple[str, ...]
                 ) -> dict[str, list[tuple[Binding, ...]]]:
    """What binds at each state of ``T`` where μ_req is infinite, per torque mode.

    Parameters
    ----------
    solver : FrictionSolver
        The μ_req solver the values came from (its N_min, motors and LPs).
    T : RouteTerms
    u, udot : ndarray (n,)
        Speed (m/s) and acceleration (m/s²) of each state.
    optimal, equal : ndarray (n,)
        μ_req of each mode (the causes are looked for where they are infinite).
    names : tuple of str
        The wheels' names.

    Returns
    -------
    dict
        ``{"optimal": [...], "equal": [...]}``: per state a tuple of :class:`Binding`
        (empty where μ_req is finite).
    """
    n = len(T)
    out: dict[str, list[tuple[Binding, ...]]] = {"optimal": [()] * n, "equal": [()] * n}
    if np.all(np.isfinite(equal)):  # optimal ≤ equal: every state crosses, nothing to name
        return out
    E, lim, b, N0, f0, Nt, ft = route_data(solver, T, u, udot)
    for i in np.flatnonzero(~np.isfinite(equal)):
        out["equal"][i] = _equal_causes(solver, b[i], E[i], lim[i], N0[i], f0[i], Nt[i], ft[i],
                                        names)
    bad = np.flatnonzero(~np.isfinite(optimal))
    if len(bad):
        for i, c in zip(bad, _optimal_causes(solver, b[bad], E[bad], lim[bad], N0[bad],
                                             f0[bad], Nt[bad], ft[bad], names), strict=True):
            out["optimal"][i] = c
    return out


def _equal_causes(solver: Any, b: float, E: np.ndarray, lim: np.ndarray, N0: np.ndarray,
                  f0: np.ndarray, Nt: np.ndarray, ft: np.ndarray, names: tuple[str, ...]
                  ) -> tuple[Binding, ...]:
    den = float(E @ solver.n)
    if not math.isfinite(b) or not np.all(np.isfinite(E)):
        return (Binding("all", "singular", math.nan),)
    if den == 0:
        return (Binding("all", "no-drive", math.nan),)
    tau = solver.n * (b / den)
    N, f = N0 + Nt @ tau, f0 + ft @ tau
    out = [Binding(w, "motor-equal", float(abs(tau[j]) - lim[j]))
           for j, w in enumerate(names) if abs(tau[j]) > lim[j] * (1 + 1e-12)]
    for j, w in enumerate(names):
        if N[j] < 0:
            out.append(Binding(w, "lift-off-equal", float(-N[j])))
        elif N[j] < solver.N_min:
            out.append(Binding(w, "floor-equal", float(solver.N_min - N[j])))
        elif N[j] == 0 and f[j] != 0:
            out.append(Binding(w, "unloaded", 0.0))
    return tuple(out) or (Binding("all", "unloaded", math.nan),)


def _optimal_causes(solver: Any, b: np.ndarray, E: np.ndarray, lim: np.ndarray,
                    N0: np.ndarray, f0: np.ndarray, Nt: np.ndarray, ft: np.ndarray,
                    names: tuple[str, ...]) -> list[tuple[Binding, ...]]:
    m, nw = E.shape
    out: list[tuple[Binding, ...]] = [()] * m
    finite, within = finite_and_driven(E, lim, b, N0, f0, Nt, ft)
    cap = np.sum(np.abs(E) * lim, axis=1)
    short = finite & ~within
    for i in np.flatnonzero(~finite):
        out[i] = (Binding("all", "singular", math.nan),)
    for i in np.flatnonzero(short):
        out[i] = (Binding("all", "drive", float(abs(b[i]) / cap[i]) if cap[i] > 0 else math.inf),)
    rest = np.flatnonzero(finite & ~short)
    if not len(rest):
        return out
    tol = 1e-7 * np.maximum(1.0, np.abs(N0[rest]).max(axis=1))
    big = np.full_like(lim[rest], 1e3 * max(float(lim.max()), 1.0))

    def least(N_min: float, bound: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        lp = phase1_lps(N_min, b[rest], bound, E[rest], N0[rest], Nt[rest])
        x = _solve(solver, "phase1", lp)
        tau = x[:, :nw]
        viol = np.abs(x[:, nw] - x[:, nw + 1]) + x[:, nw + 2:].sum(axis=1)
        return tau, viol, N0[rest] + np.einsum("nij,nj->ni", Nt[rest], tau)

    tau_l, viol_l, N_l = least(solver.N_min, lim[rest])
    unl = least(solver.N_min, big)
    viol_u, N_u = unl[1], unl[2]
    zero = least(0.0, big) if solver.N_min > 0 else unl
    for k, i in enumerate(rest):
        if viol_l[k] <= tol[k]:  # the limits can be met: a wheel at zero load needs traction
            f = f0[i] + ft[i] @ tau_l[k]
            out[i] = tuple(Binding(w, "unloaded", float(abs(f[j])))
                           for j, w in enumerate(names) if N_l[k, j] <= tol[k]) or \
                (Binding("all", "unloaded", math.nan),)
        elif viol_u[k] <= tol[k]:  # the floor can be met, but not within the motors
            # How short the wheels stay within the motors (the least violation's loads).
            short = solver.N_min - N_l[k]
            kind = "motor-floor" if solver.N_min > 0 else "motor-lift"
            out[i] = tuple(Binding(w, kind, float(short[j]))
                           for j, w in enumerate(names) if short[j] > tol[k]) or \
                (Binding("all", "drive", math.nan),)
        elif solver.N_min > 0 and zero[1][k] <= tol[k]:  # N >= 0 can, N >= N_min cannot
            out[i] = tuple(Binding(w, "floor-always", float(solver.N_min - N_u[k, j]))
                           for j, w in enumerate(names) if N_u[k, j] < solver.N_min - tol[k])
        else:
            Nz = zero[2][k]
            out[i] = tuple(Binding(w, "lift-off-always", float(-Nz[j]))
                           for j, w in enumerate(names) if Nz[j] < -tol[k])
        if not out[i]:
            out[i] = (Binding("all", "lift-off-always", math.nan),)
    return out


# ---- one-sided kink states that could not be placed ------------------------------------------

@dataclass(frozen=True)
class KinkDoubt:
    """What a kink state that could not be placed may change, for one torque mode.

    ``near``: μ_req at the nearest sample on its side; ``spread``: μ_req's change over the one
    sample spacing beyond (the one-sided limit sits at most a spacing further on); ``bound``:
    ``near + spread``, the estimate of what the missing state may need; ``low_by``: how much
    the route maximum may be too low (0 when ``bound`` stays below it: the maximum holds).
    """

    label: str
    mode: str
    near: float
    spread: float
    bound: float
    low_by: float


def _row(states: np.ndarray, c: np.ndarray) -> int | None:
    """The index of the state equal to ``c`` (a route sample, copied bit for bit), or None."""
    hit = np.flatnonzero(np.all(states == c, axis=1))
    return int(hit[0]) if len(hit) else None


def kink_doubts(prof: Any) -> list[KinkDoubt]:
    """One :class:`KinkDoubt` per skipped kink state of ``prof`` (a FrictionProfile) and mode."""
    out = []
    for sk in prof.skipped:
        rows = [_row(prof.states, c) for c in (sk.near, sk.far)]
        for mode in ("optimal", "equal"):
            v = getattr(prof, mode)
            top = prof.worst(mode)[0]
            if rows[0] is None:
                out.append(KinkDoubt(sk.label, mode, math.nan, math.nan, math.inf, math.inf))
                continue
            near = float(v[rows[0]])
            far = float(v[rows[1]]) if rows[1] is not None else near
            spread = abs(near - far) if math.isfinite(near) and math.isfinite(far) else math.inf
            bound = near + spread
            out.append(KinkDoubt(sk.label, mode, near, spread, bound,
                                 max(0.0, bound - top) if math.isfinite(top) else 0.0))
    return out


def skipped_kink_warning(prof: Any) -> str:
    """The warning for a profile's skipped kink states: which, and per mode whether the route
    maximum holds or by how much it may be too low."""
    doubts = kink_doubts(prof)
    labels = ", ".join(s.label for s in prof.skipped[:4])
    parts = []
    for mode in ("optimal", "equal"):
        d = [k for k in doubts if k.mode == mode]
        top = prof.worst(mode)[0]
        low = max((k.low_by for k in d), default=0.0)
        if not math.isfinite(top):
            parts.append(f"{mode}: the maximum is inf, which holds")
        elif low == 0:
            near = max(k.bound for k in d)
            parts.append(f"{mode}: the maximum {top:.4g} holds (the samples there need at most "
                         f"{near:.4g} with one spacing's change)")
        elif math.isfinite(low):
            parts.append(f"{mode}: the maximum {top:.4g} may be too low by up to {low:.2g} "
                         "(μ_req's change over one sample spacing there; a finer --step "
                         "narrows it)")
        else:
            parts.append(f"{mode}: the maximum {top:.4g} cannot be trusted (μ_req is infinite "
                         "beside the kink)")
    n = len(prof.skipped)
    return (f"μ_req: {n} one-sided kink state{'s' * (n != 1)} could not be placed ({labels}); "
            f"the route maximum there is that of the nearest samples: {'; '.join(parts)}")


__all__ = ["Binding", "KinkDoubt", "PHRASES", "Stretch", "kink_doubts", "route_causes",
           "skipped_kink_warning", "stretches"]
