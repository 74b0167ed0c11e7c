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

from rover_opt.core.config import integer, keys, mapping, number
from rover_opt.core.errors import ConfigError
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

    def terrain(self, seed: int) -> Terrain:
        """The base ground with the rough stretch of ``seed``."""
        f = Rough(self.feature.start, self.feature.end, int(seed), self.feature.iso_class,
                  self.feature.rms, self.feature.correlation_length, self.feature.min_wavelength)
        b = self.base
        return Terrain((*b.features, f), f"{b.name}+{self.label} seed {seed}", b.route,
                       b.profile, b.smoothing, b.soil, b.soil_patches)

    @property
    def label(self) -> str:
        f = self.feature
        return f"ISO {f.iso_class}" if f.iso_class else \
            f"rms {f.rms:g} m, correlation {f.correlation_length:g} m"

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
    seeds = tuple(range(first, first + n))
    fresh = tuple(range(first + n, first + n + m))  # never a training seed
    return GroundClass(base, Path(base_path), feature, seeds, fresh, chance)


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
    if raw is None:
        return ("mean" if ensemble else "sum"), None
    if isinstance(raw, dict):
        keys(src, "aggregate", raw, {"cvar"}, ("cvar",))
        a = number(src, "aggregate.cvar", raw["cvar"], positive=True, hi=1.0)
        return "cvar", a
    if raw in ("sum", "worst", "mean"):
        return str(raw), None
    raise ConfigError(src, "aggregate", f"unknown {str(raw)[:40]!r}; allowed: sum, worst, mean "
                      "or {cvar: α}")


__all__ = ["GroundClass", "MAX_SEEDS", "clopper_pearson_lower", "parse_aggregate",
           "parse_ground_class", "sorted_cvar"]
