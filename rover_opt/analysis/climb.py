"""The climbable step (docs/model.md §11.4): the highest sharp step up a rover crosses with
μ_req ≤ μ, by bisection on the step height, for both torque modes
(:mod:`rover_opt.analysis.friction`)."""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rover_opt.analysis.causes import kink_doubts
from rover_opt.analysis.friction import MODES, friction_profile
from rover_opt.core.compiled import cache_only
from rover_opt.core.errors import AssemblyError
from rover_opt.core.util import json_number
from rover_opt.ground.features import Step
from rover_opt.ground.terrain import Terrain
from rover_opt.rover.dynamics import RoverModel

log = logging.getLogger("rover_opt")


@dataclass(frozen=True)
class ClimbResult:
    """The highest sharp step up crossed with μ_req ≤ μ, per torque mode.

    Attributes
    ----------
    height_m : dict
        mode → height, m (``upper_bound_m`` when even the tallest tried step is crossed).
    height_over_r : dict
        mode → height / wheel radius.
    mu : float
    speed : float
    evaluations : list of (height, μ_req optimal, μ_req equal)
    notes : dict
        height → why it was not crossed, where the linkage could not be assembled on it.
    why : dict
        height → mode → what binds there (friction, with the μ_req needed and where; or, where
        μ_req is infinite, the first stretch without torques and its limits).
    doubts : dict
        mode → heights counted crossed where a one-sided kink state could not be placed and
        the samples beside it suggest it might need more than μ (the height may be lower).
    at_limit : dict
        mode → True when the highest step tried (``upper_bound_m``) was crossed.
    bracket : dict
        mode → (highest step crossed, lowest step not crossed), m, over every evaluation
        (the latter inf when every step tried was crossed): the height is known to within
        their difference.
    """

    height_m: dict[str, float]
    height_over_r: dict[str, float]
    mu: float
    speed: float
    radius: float
    upper_bound_m: float
    evaluations: list[tuple[float, float, float]]
    at_limit: dict[str, bool]
    notes: dict[float, str] = field(default_factory=dict)
    bracket: dict[str, tuple[float, float]] = field(default_factory=dict)
    why: dict[float, dict[str, str]] = field(default_factory=dict)
    doubts: dict[str, list[float]] = field(default_factory=dict)

    def why_not(self, mode: str) -> str | None:
        """What stops ``mode`` at the lowest step not crossed (None: every step was)."""
        h = self.bracket.get(mode, (0.0, math.inf))[1]
        if not math.isfinite(h):
            return None
        if h in self.notes:
            return f"the linkage cannot be assembled: {self.notes[h]}"
        return self.why.get(h, {}).get(mode)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {m: {"height_m": self.height_m[m],
                                   "height_over_r": self.height_over_r[m],
                                   "at_upper_bound": self.at_limit[m],
                                   **({"crossed_m": self.bracket[m][0],
                                       "not_crossed_m": json_number(self.bracket[m][1]),
                                       "why_not": self.why_not(m)}
                                      if m in self.bracket else {}),
                                   **({"kink_doubts_at_m": self.doubts[m]}
                                      if self.doubts.get(m) else {})} for m in MODES}
        out.update({"mu": self.mu, "speed_m_s": self.speed, "wheel_radius_m": self.radius,
                    "upper_bound_m": self.upper_bound_m,
                    "evaluations": [{"height_m": h, "mu_required_optimal": json_number(a),
                                     "mu_required_equal": json_number(b),
                                     **({"not_assembled": self.notes[h]} if h in self.notes
                                        else {})}
                                    for h, a, b in self.evaluations]})
        return out


def step_need(rover: Any, height: float, speed: float = 0.0, step: float = 2e-3,
              theta: np.ndarray | None = None, smoothing: float = 1e-3,
              notes: dict | None = None, why: dict | None = None,
              doubts: dict | None = None) -> tuple[float, float]:
    """Route maxima of μ_req (optimal, equal) over a sharp step up of ``height`` (m) at x = 0:
    inf where the linkage cannot be assembled on it (then ``notes[height]`` says where: no
    wheel can move on there, or a wheel cannot reach the ground). At rest a dead point of the
    reference wheel is marched through by another wheel (:func:`friction_profile`); at a
    speed it counts as not crossed. ``why[height]`` gets each mode's binding limit where
    friction is not enough or no torques cross; ``doubts[height]`` each mode's estimate of
    what skipped kink states may need (:func:`~rover_opt.analysis.causes.kink_doubts`)."""
    T = Terrain((Step(float(height), 0.0),), name=f"step {height:g} m", smoothing=smoothing)
    # At rest friction_profile takes the exact path (exact_model); at a speed the smoothed one.
    m = RoverModel(rover, T, exact=speed == 0)
    try:
        with cache_only():  # one height tried: its kernels' compile would not pay
            prof = friction_profile(m, theta, speed, step)
    except AssemblyError as e:
        if notes is not None:
            notes[float(height)] = str(e).split(": ", 1)[-1]
        return math.inf, math.inf
    if why is not None:
        why[float(height)] = {mode: _binding(prof, mode, m.kin.position_name) for mode in MODES}
    if doubts is not None and prof.skipped:
        doubts[float(height)] = {mode: max(d.bound for d in kink_doubts(prof) if d.mode == mode)
                                 for mode in MODES}
    return prof.worst("optimal")[0], prof.worst("equal")[0]


def _binding(prof: Any, mode: str, position: str) -> str:
    mx, at, i = prof.worst(mode)
    if math.isfinite(mx):
        return f"friction: μ_req {mx:.4g} at {position} = {at:.4f} m ({prof.kind[i]})"
    bad = prof.infeasible(mode)
    return f"no torques meet the limits at {bad[0].describe(position)}" if bad else \
        "no torques meet the limits"


def climb_height(rover: Any, mu: float | None = None, speed: float = 0.0, tol: float = 1e-3,
                 upper: float | None = None, theta: np.ndarray | None = None,
                 step: float = 2e-3, progress: Any = None) -> ClimbResult:
    """The highest sharp step up the rover crosses with μ_req ≤ ``mu``, by bisection, for both
    torque modes.

    Parameters
    ----------
    rover : RoverDescription
    mu : float, optional
        Friction coefficient (default: the description's).
    speed : float
        m/s (0: quasi-static).
    tol : float
        Bisection tolerance on the height, m.
    upper : float, optional
        The tallest step tried, m (default 4 wheel radii).
    theta : ndarray, optional
        Parameter values (default: the description's).
    step : float
        Spacing of the reference position along each crossing, m.

    Returns
    -------
    ClimbResult
        The heights assume μ_req grows with the step height (it does for the rovers shipped:
        each evaluation is listed in ``evaluations`` to check).
    """
    names = list(rover.parameters)
    th = np.array(list(rover.parameters.values()), float) if theta is None else \
        np.asarray(theta, float)
    r = float(th[names.index(rover.wheel_radius)])
    mu = rover.ground.mu if mu is None else float(mu)
    hi_lim = 4 * r if upper is None else float(upper)
    cache: dict[float, tuple[float, float]] = {}
    notes: dict[float, str] = {}
    why: dict[float, dict[str, str]] = {}
    doubts: dict[float, dict[str, float]] = {}

    def need(h: float) -> tuple[float, float]:
        if h not in cache:
            cache[h] = step_need(rover, h, speed, step, th, notes=notes, why=why, doubts=doubts)
            if progress is not None:
                progress(h, cache[h])
        return cache[h]

    heights: dict[str, float] = {}
    at_limit: dict[str, bool] = {}
    with _one_warning_for_kink_states():
        _bisect(need, mu, hi_lim, tol, cache, heights, at_limit)
    bracket = {m: _bracket(cache, k, mu, hi_lim) for k, m in enumerate(MODES)}
    evals = sorted((h, a, b) for h, (a, b) in cache.items())
    # Heights counted crossed whose skipped kink states might need more than μ.
    doubt = {m: sorted(h for h, d in doubts.items() if cache[h][k] <= mu < d[m])
             for k, m in enumerate(MODES)}
    for m, hs in doubt.items():
        if hs:
            log.warning("climb %s: at %s m a kink state could not be placed and the samples "
                        "beside it suggest it may need more than μ = %g: the height may be "
                        "lower (a finer step narrows it)", m,
                        ", ".join(f"{h:.4f}" for h in hs), mu)
    return ClimbResult(heights, {m: heights[m] / r for m in MODES}, mu, float(speed), r,
                       hi_lim, evals, at_limit, notes, bracket, why, doubt)


def _bisect(need: Any, mu: float, hi_lim: float, tol: float, cache: dict,
            heights: dict[str, float], at_limit: dict[str, bool]) -> None:
    """Each mode's bisection, from what the evaluations so far already say."""
    for k, mode in enumerate(MODES):
        # What earlier evaluations (both modes are computed at every height) already say.
        lo, hi = _bracket(cache, k, mu, hi_lim)
        if math.isinf(hi):
            if need(hi_lim)[k] <= mu:
                heights[mode], at_limit[mode] = hi_lim, True
                continue
            hi = hi_lim
        at_limit[mode] = False
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            if need(mid)[k] <= mu:
                lo = mid
            else:
                hi = mid
        heights[mode] = lo


@contextmanager
def _one_warning_for_kink_states() -> Iterator[None]:
    """The crossings' warnings that one-sided kink states could not be placed, gathered into
    one for the climb (every height tried would print its own)."""
    seen: list[str] = []

    class Gather(logging.Filter):
        def filter(self, record: logging.LogRecord) -> bool:
            if "could not be placed" in record.getMessage():
                seen.append(record.getMessage())
                return False
            return True

    f = Gather()
    log.addFilter(f)
    try:
        yield
    finally:
        log.removeFilter(f)
    if seen:
        log.warning("%s (at %d of the step heights tried)", seen[0], len(seen))


def _bracket(cache: dict[float, tuple[float, float]], k: int, mu: float, upper: float
             ) -> tuple[float, float]:
    """(highest height crossed, lowest not crossed above it) in mode ``k`` among the
    evaluations (0 and inf where there are none; a flat floor is crossed)."""
    crossed = [h for h, v in cache.items() if v[k] <= mu]
    lo = max(crossed, default=0.0)
    hi = min((h for h, v in cache.items() if v[k] > mu and h > lo), default=math.inf)
    return lo, hi


__all__ = ["ClimbResult", "climb_height", "step_need"]
