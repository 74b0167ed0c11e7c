"""Ground profiles y = y_g(x) and the wheel-centre offset path O(x) (docs/model.md §2).

A terrain is a sum of features on flat ground at y = 0. Every quantity is a CasADi
expression with exact derivatives, so the same terrain serves simulation and the NLP. This
module holds the :class:`Terrain` object, the limits of a terrain and the check of a route;
reading a terrain file is :mod:`rover_opt.ground.terrain_file`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.errors import ConfigError
from rover_opt.ground.envelope import Envelope
from rover_opt.ground.features import (
    BUMP_HALF_SAMPLES,
    SAMPLES_PER_WIDTH,
    Bump,
    Feature,
    Profile,
    Sine,
)
from rover_opt.ground.path import EnvelopePath, OffsetPath
from rover_opt.ground.soil import Soil

# Limits of a terrain (generous; beyond them a value was mistyped). Every sample and scan
# along a route grows with these, so they also bound the work.
MAX_FEATURE_HEIGHT = 10.0   # m, |height| of a feature
MIN_FEATURE_WIDTH = 1e-6    # m
MAX_FEATURE_WIDTH = 100.0   # m
MAX_ABS_X = 1000.0          # m, |centre| of a feature and |route.start|, |route.end|
MAX_ROUTE_LENGTH = 100.0    # m, the reference wheel's route (given or derived, margins included)
MAX_FEATURES = 50           # the profile is evaluated on every feature's grid: cost ~ count²
MAX_PROFILE_POINTS = 200_000
MIN_WAVELENGTH = 1e-3       # m, of a sine or of rough ground
DEFAULT_SMOOTHING = 1e-3    # m, largest departure of the smoothed envelope path
# A sine's wavelength is at least r/20 for the wheel that rolls on it (a finer one sags less than
# r/3200 under the wheel and is under-sampled by the envelope search; docs/model.md §11.1).
MIN_WAVELENGTH_PER_RADIUS = 20.0
# Vertices of the ground polyline (every feature's grid): the envelope's cost grows with them.
MAX_GROUND_POINTS = 200_000


@dataclass(frozen=True)
class Terrain:
    """A ground profile: flat ground (or a measured profile) plus a sum of features.

    Attributes
    ----------
    features : tuple of Feature
        Empty for flat ground.
    name : str
        A label for reports.
    route : tuple of float or None
        Optional (start, end) of the reference wheel's contact abscissa, m.
    profile : Profile or None
        A measured profile under the features (flat at its end heights beyond it).
    smoothing : float
        Largest distance of the smoothed wheel-centre path from the exact envelope, m.
    soil, soil_patches : Soil or None, tuple
        Soft soil everywhere, and stretches ``(from, to, Soil)`` of other soils (docs/model.md
        §18); the ground's shape is the same either way.
    """

    features: tuple[Feature, ...] = ()
    name: str = "flat"
    route: tuple[float, float] | None = None
    profile: Profile | None = None
    smoothing: float = DEFAULT_SMOOTHING
    #: Soft soil (docs/model.md §18): everywhere (``soil``), and stretches of another soil
    #: ``(from, to, Soil)`` of the ground abscissa, m; None and () for rigid ground.
    soil: Soil | None = None
    soil_patches: tuple[tuple[float, float, Soil], ...] = ()
    #: The file it was read from, named in errors found when a wheel's path is built.
    source: str = field(default="<terrain>", compare=False)
    _cache: dict = field(default_factory=dict, compare=False, repr=False, hash=False)

    @property
    def soft(self) -> bool:
        """Some of the ground is soft soil."""
        return self.soil is not None or bool(self.soil_patches)

    def soil_at(self, x: float) -> Soil | None:
        """The soil at ground abscissa ``x`` (m): the last patch holding it, else ``soil``
        (None: rigid ground there)."""
        for lo, hi, sl in reversed(self.soil_patches):
            if lo <= x <= hi:
                return sl
        return self.soil

    @property
    def smooth(self) -> bool:
        """Made of Gaussian bumps alone: the ground is analytic and the offset path exact."""
        return self.profile is None and all(isinstance(f, Bump) for f in self.features)

    # ---- symbolic profile -------------------------------------------------------------
    def y(self, x: Any) -> Any:
        """Ground height y_g(x), m (CasADi): analytic for bumps, else linear between the
        vertices of the ground polyline."""
        if self.smooth:
            out = 0 * x
            for f in self.features:
                out = out + f.y(x)
            return out
        return self._linear()(x)

    def _linear(self) -> ca.Function:
        if "linear" not in self._cache:
            lo, hi = self.span
            xv, yv = self.polyline(lo - 1.0, hi + 1.0)
            # A wall (two vertices at one x) becomes a slope 1e-9 m wide: the interpolant
            # needs increasing abscissas.
            for i in range(1, len(xv)):
                if xv[i] <= xv[i - 1]:
                    xv[i] = xv[i - 1] + 1e-9
            self._cache["linear"] = ca.interpolant("ground", "linear", [xv.tolist()],
                                                   yv.tolist())
        return self._cache["linear"]

    def heights(self, xs: np.ndarray, side: int = 1) -> np.ndarray:
        """Ground height at abscissas ``xs`` (right limits at a jump; left with side=-1), m."""
        xs = np.asarray(xs, dtype=float)
        out = np.zeros_like(xs) if self.profile is None else self.profile.values(xs, side)
        for f in self.features:
            out = out + f.values(xs, side)
        return out

    def polyline(self, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
        """Vertices of the ground between ``lo`` and ``hi``: every feature's grid and breaks,
        and two vertices (left and right limits) at every jump, m."""
        parts = [np.array([lo, hi])]
        jumps: list[float] = []
        items = list(self.features) + ([self.profile] if self.profile is not None else [])
        for f in items:
            a, b = f.support
            if b < lo or a > hi:
                continue
            parts.append(np.asarray(f.grid(), dtype=float))
            parts.append(np.asarray(f.breaks(), dtype=float))
            if not isinstance(f, Bump):
                jumps += [x for x in f.jumps() if lo <= x <= hi]
        xs = np.concatenate(parts)
        xs = np.unique(xs[(xs >= lo) & (xs <= hi)])
        ys = self.heights(xs)
        if jumps:
            js = np.unique(jumps)
            left = self.heights(js, -1)
            at = np.searchsorted(xs, js)
            xs = np.insert(xs, at, js)
            ys = np.insert(ys, at, left)
        return xs, ys

    def profile_function(self) -> ca.Function:
        """``ca.Function('ground', [x], [y, dy, ddy])``: height, slope and second derivative
        (of the linear interpolation on ground that is not analytic)."""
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

    def wheel_path(self, radius: float, x_range: tuple[float, float],
                   exact: bool = False, route: tuple[float, float] | None = None) -> Any:
        """The path of a wheel centre of ``radius`` over the ground in ``x_range``
        (:mod:`rover_opt.ground.path`): the offset path where a wheel follows bumps, else the
        envelope, smoothed (``exact=False``) or with exact kinks. Built once per arguments.
        Given the ``route`` (flat-ground abscissas, m), its length along the envelope is
        checked (:func:`check_route`) before the envelope's spline is fitted."""
        key = ("path", float(radius), tuple(map(float, x_range)), bool(exact))
        if key not in self._cache:
            self._check_resolution(radius)
            if self.smooth and not self.unfollowable_ranges(radius, x_range):
                self._cache[key] = OffsetPath(self)
            else:
                env_key = ("envelope", float(radius), tuple(map(float, x_range)))
                if env_key not in self._cache:
                    xv, yv = self.polyline(*x_range)
                    self._cache[env_key] = Envelope(xv, yv, radius)
                if route is not None:
                    check_route(self, _along(self._cache[env_key], route), radius, self.source)
                self._cache[key] = EnvelopePath(self._cache[env_key], self.smoothing, exact,
                                                self.source, self.corners())
        return self._cache[key]

    def corners(self) -> np.ndarray:
        """Abscissas where the ground's height or slope breaks (m): every feature's breaks and
        jumps and every row of a measured profile (linear between rows). Elsewhere its polyline
        samples smooth ground."""
        items = list(self.features) + ([self.profile] if self.profile is not None else [])
        xs = [x for f in items if not isinstance(f, Bump) for x in (*f.breaks(), *f.jumps())]
        return np.unique(np.asarray(xs, dtype=float))

    def _check_resolution(self, radius: float) -> None:
        """Refuse a sine finer than a wheel of ``radius`` (m) can feel: under a wheel a wave of
        length λ sags only λ²/(8r); below λ = r/``MIN_WAVELENGTH_PER_RADIUS`` (a sag of r/3200,
        31 µm for r = 0.1 m) the wheel rolls on its crests, the envelope search's r/100 grid
        sees fewer than 5 points of a wave, and its 200 vertices per wavelength put hundreds of
        thousands of vertices under one wheel (minutes of envelope search)."""
        lo = radius / MIN_WAVELENGTH_PER_RADIUS
        for i, f in enumerate(self.features):
            if isinstance(f, Sine) and f.wavelength < lo:
                raise ConfigError(self.source, f"features[{i}].wavelength", (
                    f"{f.wavelength:g} m is finer than a wheel of radius {radius:g} m can "
                    f"resolve (it rolls on the crests: the waves sag "
                    f"{f.wavelength**2 / (8 * radius):.2g} m under it); at least r/"
                    f"{MIN_WAVELENGTH_PER_RADIUS:g} = {lo:.3g} m"))

    # ---- checks ------------------------------------------------------------------------
    @property
    def span(self) -> tuple[float, float]:
        """x-range where the ground is not flat (0, 0 for flat ground)."""
        items = list(self.features) + ([self.profile] if self.profile is not None else [])
        if not items:
            return (0.0, 0.0)
        return min(f.support[0] for f in items), max(f.support[1] for f in items)

    def _samples(self, x_range: tuple[float, float] | None = None) -> np.ndarray:
        """Abscissas on each feature's own grid (its centre ± k·width/SAMPLES_PER_WIDTH over its
        support), merged and sorted, restricted to ``x_range``: a feature is sampled the same
        way wherever it lies, however narrow it is."""
        t = np.arange(-BUMP_HALF_SAMPLES, BUMP_HALF_SAMPLES + 1) / SAMPLES_PER_WIDTH
        bumps = [f for f in self.features if isinstance(f, Bump)]
        xs = np.concatenate([f.centre + f.width * t for f in bumps]) if bumps else np.empty(0)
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
        step = max((f.width for f in self.features if isinstance(f, Bump)), default=0.0) \
            / SAMPLES_PER_WIDTH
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


def check_route(terrain: Terrain, route: tuple[float, float], radius: float,
                source: str) -> None:
    """Refuse a route of the reference wheel that is not a finite interval or is longer than
    ``MAX_ROUTE_LENGTH``.

    Every command that derives a route (``Kinematics.route``, with or without a study's
    margin) checks it here. Ground a wheel cannot follow is not an error: the wheel-centre
    path is then the envelope of the wheel circle (:mod:`rover_opt.ground.envelope`).

    Parameters
    ----------
    terrain : Terrain
    route : (float, float)
        Start and end of the reference wheel's position, m.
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


def _along(env: Envelope, route: tuple[float, float]) -> tuple[float, float]:
    """The path parameters (X_start + arc length, m) where the centre first reaches the
    abscissas ``route``, from samples r/20 apart (a check of the route's length, not a state)."""
    total = float(env.lengths.sum())
    sigma = np.linspace(0.0, total, int(min(total / (env.r / 20), 1e6)) + 2)
    X = np.maximum.accumulate(env.at(sigma)["O"][0])
    x0 = float(env.pieces[0].x0)
    idx = np.minimum(np.searchsorted(X, route), len(X) - 1)
    return float(sigma[idx[0]] + x0), float(sigma[idx[1]] + x0)


def reference_bump(r: float = 0.10) -> Terrain:
    """The paper's bump, h = w = 2.25·r, centred at x = 0."""
    return Terrain(features=(Bump(2.25 * r, 2.25 * r, 0.0),), name="bump")
