"""The speed over the route: one constant speed, or a free profile chosen by the design NLP
(docs/model.md §8.7).

A free profile is written b = u² per node (m²/s²) with its slope b′ = db/ds along the reference
abscissa s (m/s² · m/m). Then u̇ = ½·db/dσ = ½·b′·g_s with g_s = ds/dσ, so eq. 54 stays
linear in (b, b′, τ); the time to cross is ∫ ds·ρ/√b (ρ = dσ/ds) and the motors' limits use
u = √b. Between nodes b′ is linear and b its integral (a quadratic): that is the profile the
NLP's trapezoid rows b_{i+1} − b_i = ½·(b′_i + b′_{i+1})·Δs describe exactly, and the one the
re-run and the forward run follow.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rover_opt.core.config import keys, mapping, number
from rover_opt.core.errors import ConfigError

PROFILES = ("constant", "free")
ENDS = ("cruise", "free")
DEFAULT_ACCEL = 0.2       # m/s², |u̇| a free profile may use unless the study says otherwise
DEFAULT_MIN_FRACTION = 0.25  # of the mean speed: the slowest a free profile may go
MAX_ACCEL = 100.0         # m/s², beyond it a value is a typo
MAX_TIME = 1e4            # s


@dataclass(frozen=True)
class FreeSpeed:
    """A free speed profile's settings (m/s, s, m/s²).

    Attributes
    ----------
    mean : float or None
        Mean speed over the route (route length along the reference wheel-centre path over the
        traversal time); the same time as a constant speed ``mean``.
    time : float or None
        Traversal time of the route, s. At most one of ``mean`` and ``time`` is given; with
        neither, the time is free (bounded by ``max``) and may be an objective.
    max, min : float
        Bounds of u at every node, m/s.
    accel : float
        Bound of |u̇| at every node, m/s².
    ends : {'cruise', 'free'}
        'cruise': the route starts and ends at the constant speed of the same time (the rover
        arrives at and leaves the route at its cruising speed, so flat margins cannot be used
        to bank time); 'free': any speeds there (the only choice when the time is free).
    """

    mean: float | None
    time: float | None
    max: float
    min: float
    accel: float
    ends: str = "cruise"

    def tightened(self, frac: float) -> FreeSpeed:
        """Bounds backed off by ``frac`` (the NLP's; the re-run checks the originals between
        nodes)."""
        return replace(self, max=self.max * (1 - frac), min=self.min * (1 + frac),
                       accel=self.accel * (1 - frac))

    def violations(self, xs: np.ndarray, u: np.ndarray, udot: np.ndarray, ref: str,
                   tol: float = 1e-9) -> list[str]:
        """The profile's limits broken at the states ``xs`` (m) with speeds ``u`` (m/s) and
        accelerations ``udot`` (m/s²), each as the worst place."""
        out = []
        for name, excess, val, lim, unit in (
                ("speed", u - self.max, u, self.max, "m/s > max"),
                ("speed", self.min - u, u, self.min, "m/s < min"),
                ("acceleration", np.abs(udot) - self.accel, np.abs(udot), self.accel,
                 "m/s² > accel")):
            k = int(np.argmax(excess))
            if excess[k] > tol * max(lim, 1.0):
                out.append(f"{ref}={xs[k]:.3f} m: {name} {val[k]:.4g} {unit.split()[0]} "
                           f"{' '.join(unit.split()[1:])} {lim:g}")
        return out

    def target_time(self, length: float) -> float | None:
        """The traversal time (s) the profile must meet over a route ``length`` (m) long, or
        None when the time is free."""
        if self.time is not None:
            return self.time
        if self.mean is not None:
            return length / self.mean
        return None

    def start_speed(self, length: float, default: float) -> float:
        """The constant speed a solve starts from (m/s): the one of the same time, or with the
        time free ``default`` (the rover's drive speed) within the bounds; not the top of the
        band, where the motors' limits vanish."""
        t = self.target_time(length)
        return float(np.clip(length / t if t is not None else default, self.min, self.max))

    def resolved(self) -> dict[str, Any]:
        out: dict[str, Any] = {"profile": "free"}
        if self.mean is not None:
            out["mean"] = self.mean
        if self.time is not None:
            out["time"] = self.time
        out.update({"max": self.max, "min": self.min, "accel": self.accel, "ends": self.ends})
        return out


def parse_speed(src: str, raw: Any, default: float, top_speed: float, lo: float,
                hi: float) -> tuple[float, FreeSpeed | None]:
    """A study's ``speed``: a number (constant, m/s) or ``{profile: free, mean|time|max, min,
    accel}``. Returns the constant (or starting) speed and the free profile (None if constant).

    Raises
    ------
    ConfigError
        Naming ``speed.<key>`` and what is allowed.
    """
    if raw is None:
        return number(src, "speed", default, lo=lo, hi=hi, unit="m/s"), None
    if not isinstance(raw, dict):
        return number(src, "speed", raw, lo=lo, hi=hi, unit="m/s"), None
    d = mapping(src, "speed", raw)
    if "profile" not in d:
        raise ConfigError(src, "speed.profile", "missing: a speed is a number (m/s) or "
                          "{profile: free, mean: U | time: T | max: U, min, accel, ends}")
    keys(src, "speed", d, {"profile", "mean", "time", "max", "min", "accel", "ends"})
    prof = d["profile"]
    if prof not in PROFILES:
        raise ConfigError(src, "speed.profile", f"{str(prof)[:40]!r} is not a profile; allowed: "
                          + ", ".join(PROFILES))
    if prof == "constant":
        extra = set(d) - {"profile", "mean"}
        if extra:
            raise ConfigError(src, f"speed.{sorted(extra)[0]}", "a constant speed takes only "
                              "mean (m/s)")
        return number(src, "speed.mean", d.get("mean", default), lo=lo, hi=hi, unit="m/s"), None
    if "mean" in d and "time" in d:
        raise ConfigError(src, "speed.time", "give mean or time (they say the same), not both")
    vmax = number(src, "speed.max", d.get("max", top_speed), lo=lo, hi=hi, unit="m/s")
    if vmax > top_speed:  # the motors' no-load speed: a profile above it is infeasible
        raise ConfigError(src, "speed.max", f"{vmax:g} m/s is above the rover's drive.top_speed "
                          f"({top_speed:g} m/s)")
    mean = number(src, "speed.mean", d["mean"], lo=lo, hi=hi, unit="m/s") if "mean" in d else None
    time = (number(src, "speed.time", d["time"], lo=1e-3, hi=MAX_TIME, unit="s")
            if "time" in d else None)
    if mean is not None and mean > vmax:
        raise ConfigError(src, "speed.mean", f"{mean:g} m/s is above speed.max ({vmax:g} m/s)")
    base = mean if mean is not None else (vmax if time is None else None)
    vmin_default = max(DEFAULT_MIN_FRACTION * (base if base is not None else vmax), lo)
    vmin = number(src, "speed.min", d.get("min", vmin_default), lo=lo, hi=hi, unit="m/s")
    if vmin > vmax:
        raise ConfigError(src, "speed.min", f"{vmin:g} m/s is above speed.max ({vmax:g} m/s)")
    if mean is not None and vmin > mean:
        raise ConfigError(src, "speed.min", f"{vmin:g} m/s is above speed.mean ({mean:g} m/s)")
    accel = number(src, "speed.accel", d.get("accel", DEFAULT_ACCEL), lo=1e-6, hi=MAX_ACCEL,
                   unit="m/s²")
    timed = mean is not None or time is not None
    ends = d.get("ends", "cruise" if timed else "free")
    if ends not in ENDS:
        raise ConfigError(src, "speed.ends", f"{str(ends)[:40]!r} is not allowed; allowed: "
                          + ", ".join(ENDS))
    if ends == "cruise" and not timed:
        raise ConfigError(src, "speed.ends", "cruise (the constant speed of the same time) "
                          "needs mean or time; with the time free the ends are free")
    start = mean if mean is not None else float(np.clip(default, vmin, vmax))
    return start, FreeSpeed(mean, time, vmax, vmin, accel, ends)


@dataclass(frozen=True)
class SpeedProfile:
    """A speed profile along the reference abscissa: node values b_i = u_i² and slopes
    b′_i = db/ds; between nodes b′ is linear and b = b_i + ∫b′ (quadratic).

    Attributes
    ----------
    xs : ndarray (n,)
        Node abscissas, m.
    b, bp : ndarray (n,)
        u² (m²/s²) and db/ds (m/s²) at the nodes.
    """

    xs: np.ndarray
    b: np.ndarray
    bp: np.ndarray

    @classmethod
    def constant(cls, xs: np.ndarray, speed: float) -> SpeedProfile:
        xs = np.asarray(xs, float)
        return cls(xs, np.full(len(xs), speed**2), np.zeros(len(xs)))

    def at(self, x: np.ndarray, g_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """u (m/s) and u̇ = ½·(db/ds)·g_s (m/s²) at abscissas ``x`` (m) with ds/dσ ``g_s``."""
        b, db = self.values(x)
        u = np.sqrt(np.maximum(b, 0.0))
        return u, 0.5 * db * np.asarray(g_s, float)

    def values(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """b and db/ds at ``x`` (clamped to the nodes' span). Within an interval b starts at
        the left node's value; the trapezoid rows make it end at the right node's."""
        xs = self.xs
        x = np.clip(np.asarray(x, float), xs[0], xs[-1])
        i = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, len(xs) - 2)
        h = xs[i + 1] - xs[i]
        dx = x - xs[i]
        slope = (self.bp[i + 1] - self.bp[i]) / h
        return self.b[i] + self.bp[i] * dx + 0.5 * slope * dx**2, self.bp[i] + slope * dx


def traversal_time(sigma: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Time (s) at each state of a route, from arc length σ (m) and speed u (m/s): the
    trapezoid of dσ/u."""
    inv = 1.0 / np.asarray(u, float)
    return np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * np.diff(sigma))])


__all__ = ["DEFAULT_ACCEL", "FreeSpeed", "SpeedProfile", "parse_speed", "traversal_time"]
