"""Ground profiles y = y_g(x) and the wheel-centre offset path O(x) (docs/model.md §2).

A terrain is a sum of features on flat ground at y = 0. Every quantity is a CasADi
expression with exact derivatives, so the same terrain serves simulation and the NLP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .errors import ConfigError
from .validate import brief, keys, label, mapping, number, read_yaml, sequence

FEATURE_TYPES = ("bump",)

# Limits of a terrain (generous; beyond them a value was mistyped). Every sample and scan
# along a route grows with these, so they also bound the work.
MAX_FEATURE_HEIGHT = 10.0   # m, |height| of a feature
MIN_FEATURE_WIDTH = 1e-6    # m
MAX_FEATURE_WIDTH = 100.0   # m
MAX_ABS_X = 1000.0          # m, |centre| of a feature and |route.start|, |route.end|
MAX_ROUTE_LENGTH = 100.0    # m, the reference wheel's route (given or derived, margins included)
MAX_FEATURES = 50           # the profile is evaluated on every feature's grid: cost ~ count²
# Followability is sampled on each feature's own grid: its centre ± k·width/SAMPLES_PER_WIDTH
# over its support (±4.6 widths), which resolves a Gaussian's curvature peaks for any width.
SAMPLES_PER_WIDTH = 200
_HALF_SAMPLES = int(4.6 * SAMPLES_PER_WIDTH)


@dataclass(frozen=True)
class Bump:
    """Gaussian bump h·exp(−((x − centre)/w)²).

    Parameters
    ----------
    height : float
        h, m (negative for a dip).
    width : float
        w, m (> 0).
    centre : float
        Abscissa of the crest, m.
    """

    height: float
    width: float
    centre: float = 0.0

    def y(self, x: Any) -> Any:
        return self.height * ca.exp(-(((x - self.centre) / self.width) ** 2))

    @property
    def support(self) -> tuple[float, float]:
        """x-range outside which the feature is below 1e-9 of its height."""
        half = 4.6 * self.width  # exp(-4.6²) ≈ 6e-10
        return self.centre - half, self.centre + half


@dataclass(frozen=True)
class Terrain:
    """A ground profile: flat ground plus a sum of features.

    Attributes
    ----------
    features : tuple of Bump
        Empty for flat ground.
    name : str
        A label for reports.
    route : tuple of float or None
        Optional (start, end) of the reference wheel's contact abscissa, m.
    """

    features: tuple[Bump, ...] = ()
    name: str = "flat"
    route: tuple[float, float] | None = None
    _cache: dict = field(default_factory=dict, compare=False, repr=False, hash=False)

    # ---- symbolic profile -------------------------------------------------------------
    def y(self, x: Any) -> Any:
        """Ground height y_g(x), m."""
        out = 0 * x
        for f in self.features:
            out = out + f.y(x)
        return out

    def profile_function(self) -> ca.Function:
        """``ca.Function('ground', [x], [y, dy, ddy])``: height, slope and second derivative."""
        if "profile" not in self._cache:
            x = ca.SX.sym("x")
            y = self.y(x)
            dy = ca.gradient(y, x)
            ddy = ca.gradient(dy, x)
            self._cache["profile"] = ca.Function("ground", [x], [y, dy, ddy],
                                                 ["x"], ["y", "dy", "ddy"])
        return self._cache["profile"]

    def frame(self, x: Any) -> tuple[Any, Any, Any]:
        """Ground point, unit tangent ê_t and unit normal n̂ at abscissa ``x``."""
        y = self.y(x)
        dy = ca.jacobian(y, x) if isinstance(x, (ca.SX, ca.MX)) else None
        if dy is None:
            raise TypeError("frame() needs a CasADi symbol")
        s = ca.sqrt(1 + dy**2)
        et = ca.vertcat(1, dy) / s
        n = ca.vertcat(-dy, 1) / s
        return ca.vertcat(x, y), et, n

    def offset_path(self, x: Any, r: Any) -> tuple[Any, Any, Any]:
        """Wheel-centre path O(x) = (x, y_g) + r·n̂ with ê_t and n̂ at the contact."""
        p, et, n = self.frame(x)
        return p + r * n, et, n

    # ---- checks ------------------------------------------------------------------------
    @property
    def span(self) -> tuple[float, float]:
        """x-range where the ground is not flat (0, 0 for flat ground)."""
        if not self.features:
            return (0.0, 0.0)
        lo = min(f.support[0] for f in self.features)
        hi = max(f.support[1] for f in self.features)
        return lo, hi

    def _samples(self, x_range: tuple[float, float] | None = None) -> np.ndarray:
        """Abscissas on each feature's own grid (its centre ± k·width/SAMPLES_PER_WIDTH over its
        support), merged and sorted, restricted to ``x_range``: a feature is sampled the same
        way wherever it lies, however narrow it is."""
        t = np.arange(-_HALF_SAMPLES, _HALF_SAMPLES + 1) / SAMPLES_PER_WIDTH
        xs = np.concatenate([f.centre + f.width * t for f in self.features]) if self.features \
            else np.empty(0)
        if x_range is not None:
            xs = xs[(xs >= x_range[0]) & (xs <= x_range[1])]
        return np.unique(xs)

    def _curvature(self, xs: np.ndarray) -> np.ndarray:
        """κ = y''/(1 + y'²)^{3/2} of the whole profile at ``xs`` (1/m, > 0 concave)."""
        if len(xs) == 0:
            return np.empty(0)
        f = self.profile_function().map(len(xs))
        _, dy, ddy = (np.asarray(v).ravel() for v in f(xs.reshape(1, -1)))
        return ddy / (1 + dy**2) ** 1.5

    def unfollowable_ranges(self, radius: float, x_range: tuple[float, float] | None = None
                            ) -> list[tuple[float, float]]:
        """x-ranges where a wheel of ``radius`` cannot follow the ground.

        The offset path is valid where the concave radius of curvature is ≥ r, i.e.
        where r·κ < 1 with κ = y''/(1 + y'²)^{3/2} (docs/model.md §2). The whole profile is
        evaluated on every feature's own grid (see ``SAMPLES_PER_WIDTH``), so the answer does
        not depend on where a fixed grid would fall and costs the same for any span.

        Parameters
        ----------
        radius : float
            Wheel radius r, m.
        x_range : (float, float), optional
            Range to check, m; default: the whole terrain.

        Returns
        -------
        list of (float, float)
            Closed x-ranges (m) spanned by the samples where r·κ ≥ 1, in order; empty when the
            wheel can follow everywhere.
        """
        if x_range is not None and x_range[1] <= x_range[0]:
            return []
        xs = self._samples(x_range)
        bad = radius * self._curvature(xs) >= 1.0
        # Consecutive samples further apart than any grid's step lie on different features with
        # unsampled (flat) ground between them: a range does not run across that gap.
        step = max((f.width for f in self.features), default=0.0) / SAMPLES_PER_WIDTH
        joined = np.diff(xs) <= 1.5 * step
        out: list[tuple[float, float]] = []
        i = 0
        while i < len(xs):
            if bad[i]:
                j = i
                while j + 1 < len(xs) and bad[j + 1] and joined[j]:
                    j += 1
                out.append((float(xs[i]), float(xs[j])))
                i = j + 1
            else:
                i += 1
        return out

    def min_concave_radius(self) -> float:
        """Smallest concave radius of curvature of the ground, m (inf if none), sampled on
        every feature's own grid like :meth:`unfollowable_ranges`."""
        kappa = self._curvature(self._samples())
        kmax = kappa.max() if len(kappa) else 0.0
        return math.inf if kmax <= 0 else float(1 / kmax)


FLAT = Terrain()
#: The paper's bump shipped with the package: the terrain when none is named.
REFERENCE_TERRAIN = Path(__file__).parent / "data" / "bump.yaml"


def _fmt_range(a: float, b: float) -> str:
    """``[a, b]`` with as many decimals (3 at least) as show that the ends differ and that a
    non-zero end is not zero."""
    for d in range(3, 13):
        fa, fb = f"{a:.{d}f}", f"{b:.{d}f}"
        if (fa != fb or a == b) and (float(fa) != 0 or a == 0) and (float(fb) != 0 or b == 0):
            return f"[{fa}, {fb}]"
    return f"[{a!r}, {b!r}]"


def check_route(terrain: Terrain, route: tuple[float, float], radius: float,
                source: str) -> None:
    """Refuse a route of the reference wheel that is not a finite interval, is longer than
    ``MAX_ROUTE_LENGTH``, or where a wheel of ``radius`` cannot follow the ground.

    Every command that derives a route (``Kinematics.route``, with or without a study's
    margin) checks it here.

    Parameters
    ----------
    terrain : Terrain
    route : (float, float)
        Start and end of the reference wheel's contact abscissa, m.
    radius : float
        Wheel radius, m.
    source : str
        The terrain file, named in the error.

    Raises
    ------
    ConfigError
        Key ``route`` when the terrain gives its route, else ``features`` (the route is derived
        from them), with a hint to give the terrain a ``route``.
    """
    a, b = float(route[0]), float(route[1])
    given = terrain.route is not None
    key = "route" if given else "features"
    if not (math.isfinite(a) and math.isfinite(b) and a < b):
        raise ConfigError(source, key, f"the route [{a:g}, {b:g}] m is not a finite interval")
    if b - a > MAX_ROUTE_LENGTH:
        hint = "" if given else ("; the route is derived from the features: give the terrain a "
                                 f"`route: {{start, end}}` at most {MAX_ROUTE_LENGTH:g} m long")
        raise ConfigError(source, key, f"the route of the reference wheel [{a:.3f}, {b:.3f}] m "
                          f"is {b - a:.4g} m long; at most {MAX_ROUTE_LENGTH:g} m{hint}")
    bad = terrain.unfollowable_ranges(radius, (a, b))
    if bad:
        raise ConfigError(source, "features", f"a wheel of radius {radius:g} m cannot follow the "
                          f"ground for x in {_fmt_range(*bad[0])} m (concave radius < r)")


def reference_bump(r: float = 0.10) -> Terrain:
    """The paper's bump, h = w = 2.25·r, centred at x = 0."""
    return Terrain(features=(Bump(2.25 * r, 2.25 * r, 0.0),), name="bump")


def terrain_from_dict(data: Any, source: str = "<dict>") -> Terrain:
    """Build a :class:`Terrain` from a mapping (the YAML ``terrain`` document).

    Keys: ``name`` (str), ``features`` (list of ``{type: bump, height, width, centre}``, m),
    ``route`` (optional ``{start, end}``: reference wheel contact abscissa, m).

    Raises
    ------
    ConfigError
        For unknown or missing keys, non-numbers, and values beyond the limits of this module:
        |height| ≤ ``MAX_FEATURE_HEIGHT``, width in [``MIN_FEATURE_WIDTH``,
        ``MAX_FEATURE_WIDTH``], |centre|, |route.start|, |route.end| ≤ ``MAX_ABS_X``, at most
        ``MAX_FEATURES`` features and a route at most ``MAX_ROUTE_LENGTH`` long.
    """
    d = mapping(source, "<top>", data)
    keys(source, "", d, {"name", "features", "route"})
    name = label(source, "name", d.get("name", "terrain"))
    feats = []
    raw = d.get("features", []) or []
    if not isinstance(raw, list):
        raise ConfigError(source, "features", "must be a list")
    sequence(source, "features", raw, MAX_FEATURES)
    for i, f in enumerate(raw):
        key = f"features[{i}]"
        f = mapping(source, key, f)
        typ = f.get("type")
        if not isinstance(typ, str) or typ not in FEATURE_TYPES:
            raise ConfigError(source, key + ".type",
                              f"unknown {brief(typ)}; allowed: {', '.join(FEATURE_TYPES)}")
        keys(source, key, f, {"type", "height", "width", "centre"}, ("height", "width"))
        w = f["width"]
        if isinstance(w, (int, float)) and not isinstance(w, bool) and w <= 0:
            raise ConfigError(source, key + ".width", f"must be > 0, got {w:g}")
        feats.append(Bump(
            number(source, key + ".height", f["height"], lo=-MAX_FEATURE_HEIGHT,
                   hi=MAX_FEATURE_HEIGHT, unit="m"),
            number(source, key + ".width", w, lo=MIN_FEATURE_WIDTH, hi=MAX_FEATURE_WIDTH,
                   unit="m"),
            number(source, key + ".centre", f.get("centre", 0.0), lo=-MAX_ABS_X, hi=MAX_ABS_X,
                   unit="m")))
    route = None
    if "route" in d:
        rt = d["route"]
        if not isinstance(rt, dict) or set(rt) != {"start", "end"}:
            raise ConfigError(source, "route", "must be a mapping with keys start and end (m)")
        route = tuple(number(source, f"route.{k}", rt[k], lo=-MAX_ABS_X, hi=MAX_ABS_X, unit="m")
                      for k in ("start", "end"))
        if route[1] <= route[0]:
            raise ConfigError(source, "route.end", "must be greater than route.start")
        if route[1] - route[0] > MAX_ROUTE_LENGTH:
            raise ConfigError(source, "route.end", f"the route is {route[1] - route[0]:g} m long; "
                              f"at most {MAX_ROUTE_LENGTH:g} m")
    return Terrain(features=tuple(feats), name=name, route=route)


def load_terrain(path: str | Path) -> Terrain:
    """Load a terrain YAML file."""
    return terrain_from_dict(read_yaml(path), str(path))
