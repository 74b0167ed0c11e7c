"""Ground profiles y = y_g(x) and the wheel-centre offset path O(x) (DESIGN.md §2).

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
from .validate import number, read_yaml

FEATURE_TYPES = ("bump",)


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

    def unfollowable_ranges(self, radius: float, x_range: tuple[float, float] | None = None,
                            step: float = 2e-4) -> list[tuple[float, float]]:
        """x-ranges where a wheel of ``radius`` cannot follow the ground.

        The offset path is valid where the concave radius of curvature is ≥ r, i.e.
        where r·κ < 1 with κ = y''/(1 + y'²)^{3/2} (DESIGN.md §2).

        Parameters
        ----------
        radius : float
            Wheel radius r, m.
        x_range : (float, float), optional
            Range to scan, m; default: the terrain span with a margin.
        step : float
            Scan step, m.

        Returns
        -------
        list of (float, float)
            Closed x-ranges (m), empty when the wheel can follow everywhere.
        """
        lo, hi = x_range if x_range is not None else self.span
        if hi <= lo:
            return []
        xs = np.arange(lo, hi + step, step)
        _, dy, ddy = (np.asarray(v).ravel() for v in self.profile_function()(xs))
        kappa = ddy / (1 + dy**2) ** 1.5
        bad = radius * kappa >= 1.0
        out: list[tuple[float, float]] = []
        i = 0
        while i < len(xs):
            if bad[i]:
                j = i
                while j + 1 < len(xs) and bad[j + 1]:
                    j += 1
                out.append((float(xs[i]), float(xs[j])))
                i = j + 1
            else:
                i += 1
        return out

    def min_concave_radius(self) -> float:
        """Smallest concave radius of curvature over the span, m (inf if none)."""
        lo, hi = self.span
        if hi <= lo:
            return math.inf
        xs = np.linspace(lo, hi, 20001)
        _, dy, ddy = (np.asarray(v).ravel() for v in self.profile_function()(xs))
        kappa = ddy / (1 + dy**2) ** 1.5
        kmax = kappa.max()
        return math.inf if kmax <= 0 else float(1 / kmax)


FLAT = Terrain()


def check_followable(terrain: Terrain, radius: float, x_range: tuple[float, float],
                     source: str) -> None:
    """Raise a ConfigError naming the x-range where a wheel of ``radius`` leaves the ground."""
    bad = terrain.unfollowable_ranges(radius, x_range)
    if bad:
        a, b = bad[0]
        raise ConfigError(source, "features", f"a wheel of radius {radius:g} m cannot follow the "
                          f"ground for x in [{a:.3f}, {b:.3f}] m (concave radius < r)")


def reference_bump(r: float = 0.10) -> Terrain:
    """The paper's bump, h = w = 2.25·r, centred at x = 0."""
    return Terrain(features=(Bump(2.25 * r, 2.25 * r, 0.0),), name="bump")


def terrain_from_dict(data: Any, source: str = "<dict>") -> Terrain:
    """Build a :class:`Terrain` from a mapping (the YAML ``terrain`` document).

    Keys: ``name`` (str), ``features`` (list of ``{type: bump, height, width, centre}``),
    ``route`` (optional ``{start, end}``: reference wheel contact abscissa, m).
    """
    if not isinstance(data, dict):
        raise ConfigError(source, "<top>", "a terrain file must be a mapping")
    allowed = {"name", "features", "route"}
    for k in data:
        if k not in allowed:
            raise ConfigError(source, str(k), f"unknown key; allowed: {', '.join(sorted(allowed))}")
    feats = []
    raw = data.get("features", []) or []
    if not isinstance(raw, list):
        raise ConfigError(source, "features", "must be a list")
    for i, f in enumerate(raw):
        key = f"features[{i}]"
        if not isinstance(f, dict):
            raise ConfigError(source, key, "must be a mapping")
        typ = f.get("type")
        if typ not in FEATURE_TYPES:
            raise ConfigError(source, key + ".type", f"unknown {typ!r}; allowed: {FEATURE_TYPES}")
        for k in f:
            if k not in ("type", "height", "width", "centre"):
                raise ConfigError(source, f"{key}.{k}",
                                  "unknown key; allowed: type, height, width, centre")
        for k in ("height", "width"):
            if k not in f:
                raise ConfigError(source, f"{key}.{k}", "missing")
        feats.append(Bump(number(source, key + ".height", f["height"]),
                          number(source, key + ".width", f["width"], positive=True),
                          number(source, key + ".centre", f.get("centre", 0.0))))
    route = None
    if "route" in data:
        rt = data["route"]
        if not isinstance(rt, dict) or set(rt) != {"start", "end"}:
            raise ConfigError(source, "route", "must be a mapping with keys start and end (m)")
        route = (number(source, "route.start", rt["start"]), number(source, "route.end", rt["end"]))
        if route[1] <= route[0]:
            raise ConfigError(source, "route.end", "must be greater than route.start")
    return Terrain(features=tuple(feats), name=str(data.get("name", "terrain")), route=route)


def load_terrain(path: str | Path) -> Terrain:
    """Load a terrain YAML file."""
    return terrain_from_dict(read_yaml(path), str(path))
