"""Design for a class of ground, not one profile (docs/model.md §20): a study's
``ground_class`` block, the seeded rough profiles it stands for, and the statistics of a
design on fresh seeds.

A study names ``ground_class:`` instead of ``terrain:``::

    ground_class:
      base: ../configs/flat.yaml   # the ground the rough stretch lies on (default: flat)
      class: C                     # ISO 8608 (A–H), or rms: m with correlation_length: m
      from: -0.5                   # where the rough stretch starts, m (default: −length/2)
      length: 1.0                  # m
      seeds: 4                     # training profiles: seeds first_seed … first_seed+N−1
      first_seed: 1
      fresh: 16                    # out-of-sample profiles, seeds after those (default: 4·N,
                                   # or as many as the chance needs if more)
      chance: 0.8                  # every constraint holds on fresh ground with at least this
                                   # probability (the 95 % lower confidence bound)
    aggregate: mean                # or worst, or {cvar: 0.25}

Each training profile is a scenario of one shared design (a course, docs/model.md §11.5);
``mean`` is the sample average, ``{cvar: α}`` the mean of the worst α fraction by the usual
epigraph (Rockafellar–Uryasev), both over objectives normalized by their mean at the initial
design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rover_opt.core.config import choice, integer, keys, mapping, number
from rover_opt.core.errors import ConfigError
from rover_opt.design.nlp.course import AGGREGATES
from rover_opt.design.scenario import Scenario
from rover_opt.ground.features import Rough
from rover_opt.ground.terrain import FLAT, Terrain
from rover_opt.ground.terrain_file import _feature, load_terrain

#: Training profiles in one NLP (every one a full design NLP: 32 of 100 nodes are ~250,000
#: unknowns); more need the decomposition of issue 25's item 4, not built yet.
MAX_SEEDS = 32
MAX_FRESH = 256
#: Confidence of the lower bound on the chance that a fresh profile keeps every constraint.
CONFIDENCE = 0.95
GROUND_CLASS_KEYS = {"base", "class", "rms", "correlation_length", "min_wavelength", "from",
                     "length", "seeds", "first_seed", "fresh", "chance"}


@dataclass(frozen=True)
class GroundClass:
    """A class of ground: ``base`` with one seeded rough stretch of ``feature`` (its seed
    replaced per profile); ``seeds`` training and ``fresh`` out-of-sample seeds, disjoint."""

    base: Terrain
    base_path: Path
    feature: Rough
    seeds: tuple[int, ...]
    fresh: tuple[int, ...]
    chance: float
    #: The study file: a profile's errors name it and ``ground_class``.
    source: str = "<study>"

    def terrain(self, seed: int) -> Terrain:
        """The base ground with the rough stretch of ``seed``."""
        f = Rough(self.feature.start, self.feature.end, int(seed), self.feature.iso_class,
                  self.feature.rms, self.feature.correlation_length, self.feature.min_wavelength)
        b = self.base
        return Terrain((*b.features, f), f"{b.name}+{self.label} seed {seed}", b.route,
                       b.profile, b.smoothing, b.soil, b.soil_patches,
                       source=f"{self.source}: ground_class (seed {seed})")

    @property
    def label(self) -> str:
        f = self.feature
        return f"ISO {f.iso_class}" if f.iso_class else \
            f"rms {f.rms:g} m, correlation {f.correlation_length:g} m"

    def check_crossed(self, lo: float, hi: float) -> None:
        """Refuse a rough stretch that no wheel crosses: ``[lo, hi]`` is the ground the
        wheels' contacts cover over the route, m."""
        f = self.feature
        if f.end <= lo or f.start >= hi:
            raise ConfigError(self.source, "ground_class.from", f"the rough stretch "
                              f"[{f.start:g}, {f.end:g}] m is off the route: the wheels cross "
                              f"[{lo:.3f}, {hi:.3f}] m; move it (from) or lengthen the base "
                              "ground's route")

    def scenarios(self) -> tuple[Scenario, ...]:
        """One scenario per training seed, weight 1 each."""
        return tuple(Scenario(f"seed_{s}", self.base_path, 1.0, {}, {}, self.terrain(s))
                     for s in self.seeds)

    def resolved(self) -> dict[str, Any]:
        f = self.feature
        out: dict[str, Any] = {"base": str(self.base_path), "from": f.start,
                               "length": f.end - f.start, "min_wavelength": f.min_wavelength,
                               "seeds": len(self.seeds), "first_seed": self.seeds[0],
                               "fresh": len(self.fresh), "chance": self.chance}
        if f.iso_class:
            out["class"] = f.iso_class
        else:
            out.update(rms=f.rms, correlation_length=f.correlation_length)
        return out


def parse_ground_class(src: str, raw: Any, resolve: Any,
                       wheel_radius: float | None = None) -> GroundClass:
    """The ``ground_class`` block of a study.

    Parameters
    ----------
    src : str
        The study file (named in errors).
    raw : Any
        The YAML value.
    resolve : callable
        ``resolve(key, value) -> Path``: the study's file-key check.
    wheel_radius : float, optional
        m: a base ground written in wheel radii (docs/model.md §2) is scaled by it.

    Raises
    ------
    ConfigError
        Naming ``ground_class.<key>``.
    """
    key = "ground_class"
    d = mapping(src, key, raw)
    keys(src, key, d, GROUND_CLASS_KEYS, ("length", "seeds"))
    if d.get("base") is not None:
        base_path = resolve(f"{key}.base", d["base"])
        base = load_terrain(base_path, wheel_radius)
    else:  # flat ground
        base_path, base = Path("flat"), FLAT
    length = number(src, f"{key}.length", d["length"], positive=True, hi=50.0, unit="m")
    start = number(src, f"{key}.from", d.get("from", -0.5 * length), lo=-1e3, hi=1e3, unit="m")
    n = integer(src, f"{key}.seeds", d["seeds"], lo=1, hi=MAX_SEEDS)
    first = integer(src, f"{key}.first_seed", d.get("first_seed", 1), lo=0, hi=2**31)
    chance = number(src, f"{key}.chance", d.get("chance", 0.8), positive=True, hi=1.0)
    if chance >= 1:
        raise ConfigError(src, f"{key}.chance", "must be < 1: no finite number of fresh "
                          "profiles shows a certainty")
    # The fewest fresh profiles that, all keeping every constraint, can show the chance.
    need = math.ceil(math.log(1 - CONFIDENCE) / math.log(chance)) if chance < 1 else math.inf
    m = integer(src, f"{key}.fresh", d.get("fresh", max(4 * n, min(need, MAX_FRESH))), lo=1,
                hi=MAX_FRESH)
    best = clopper_pearson_lower(m, m)
    if best < chance:
        raise ConfigError(src, f"{key}.chance", f"{m} fresh profiles, all keeping every "
                          f"constraint, show at most {best:.3f} ({CONFIDENCE:.0%} lower bound); "
                          f"{chance:g} needs at least {need} (ground_class.fresh, at most "
                          f"{MAX_FRESH}) or a lower chance")
    # The rough stretch as a terrain file would write it: the same checks and messages.
    spec = {"type": "rough", "from": start, "to": start + length, "seed": first,
            **{k: d[k] for k in ("class", "rms", "correlation_length", "min_wavelength")
               if k in d}}
    feature = _feature(src, key, spec)
    assert isinstance(feature, Rough)
    if feature.rms is not None and feature.rms <= 0:
        raise ConfigError(src, f"{key}.rms", "must be > 0: ground of rms 0 is flat, the same "
                          "for every seed")
    seeds = tuple(range(first, first + n))
    fresh = tuple(range(first + n, first + n + m))  # never a training seed
    return GroundClass(base, Path(base_path), feature, seeds, fresh, chance, src)


def clopper_pearson_lower(k: int, m: int, confidence: float = CONFIDENCE) -> float:
    """The exact one-sided lower confidence bound on a probability from ``k`` successes in
    ``m`` trials (Clopper–Pearson): the p at which P(X ≥ k | m, p) = 1 − confidence."""
    if k <= 0:
        return 0.0
    alpha = 1.0 - confidence

    def upper_tail(p: float) -> float:
        return sum(math.comb(m, j) * p**j * (1 - p) ** (m - j) for j in range(k, m + 1))

    lo, hi = 0.0, 1.0
    for _ in range(60):  # the tail grows with p: bisection to 1e-18
        mid = 0.5 * (lo + hi)
        if upper_tail(mid) < alpha:
            lo = mid
        else:
            hi = mid
    return lo


def _numbers(values: list[Any]) -> list[float]:
    """The numeric values (bools and texts left out), as floats."""
    return [float(v) for v in values
            if isinstance(v, (int, float)) and not isinstance(v, bool)]


def sample_stats(values: list[Any]) -> dict[str, Any]:
    """Mean, standard deviation (n − 1) and the 95 % t interval of the mean of the finite
    ``values``; the others (inf, NaN, or not numbers) are counted in ``not_finite``, and
    ``mean`` is ±inf where one of them is (a profile it cannot cross is not averaged away)."""
    nums = _numbers(values)
    v = np.array([x for x in nums if math.isfinite(x)])
    infinite = [x for x in nums if math.isinf(x)]
    out: dict[str, Any] = {"n": int(len(v)), "not_finite": len(values) - int(len(v))}
    if infinite:
        return {**out, "mean": math.inf if max(infinite) > 0 else -math.inf,
                "std": math.nan, "ci95": [math.nan, math.nan]}
    if len(v) == 0:
        return {**out, "mean": math.nan, "std": math.nan, "ci95": [math.nan, math.nan]}
    mean = float(v.mean())
    std = float(v.std(ddof=1)) if len(v) > 1 else math.nan
    half = t975(len(v) - 1) * std / math.sqrt(len(v)) if len(v) > 1 else math.nan
    return {**out, "mean": mean, "std": std, "ci95": [mean - half, mean + half],
            "min": float(v.min()), "max": float(v.max())}


def mean_over(per: dict[str, dict[str, Any]]) -> dict[str, float]:
    """Per metric, :func:`sample_stats`'s mean over scenarios: a ground class's figure."""
    names = list(dict.fromkeys(k for v in per.values() for k in v))
    return {k: sample_stats([v.get(k, math.nan) for v in per.values()])["mean"]
            for k in names}


#: Two-sided 97.5 % quantiles of Student's t for 1–30 degrees of freedom.
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t975(df: int) -> float:
    """Student's t 97.5 % quantile (a 95 % two-sided interval) for ``df`` ≥ 1 degrees of
    freedom: the table to 30, the Cornish–Fisher expansion beyond (error below 1e-4)."""
    if df <= len(_T975):
        return _T975[df - 1]
    z = 1.959964
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def sorted_cvar(losses: list[float] | np.ndarray, alpha: float) -> float:
    """CVaR_α of equally likely ``losses`` by sorting: the mean of the worst α fraction, the
    boundary sample counted by the fraction of it that falls inside (Acerbi–Tasche)."""
    v = np.sort(np.asarray(losses, dtype=float))[::-1]
    k = alpha * len(v)
    whole = int(math.floor(k + 1e-12))
    total = float(v[:whole].sum()) + ((k - whole) * float(v[whole]) if whole < len(v) else 0.0)
    return total / k


def parse_aggregate(src: str, raw: Any, ensemble: bool) -> tuple[str, float | None]:
    """``aggregate``: 'sum', 'worst', 'mean' or ``{cvar: α}`` (0 < α ≤ 1) → (name, α);
    ``ensemble``: a ground class, whose default is the mean (a course's is the sum)."""
    if isinstance(raw, dict):
        keys(src, "aggregate", raw, {"cvar"}, ("cvar",))
        a = number(src, "aggregate.cvar", raw["cvar"], positive=True, hi=1.0)
        return "cvar", a
    return choice(src, "aggregate", raw or ("mean" if ensemble else "sum"),
                  tuple(a for a in AGGREGATES if a != "cvar"), "the aggregates (or {cvar: α})"
                  ), None


__all__ = ["GroundClass", "MAX_SEEDS", "clopper_pearson_lower", "mean_over", "parse_aggregate",
           "parse_ground_class", "sample_stats", "sorted_cvar", "t975"]
