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

from rover_opt.core.config import brief, integer, keys, label, mapping, number, read_yaml, sequence
from rover_opt.core.errors import ConfigError
from rover_opt.ground.features import (
    ISO_CLASSES,
    SAMPLES_PER_WIDTH,
    Bump,
    Feature,
    Profile,
    Ramp,
    Rough,
    Sine,
    Step,
)

FEATURE_TYPES = ("bump", "step", "ramp", "sine", "rough")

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
# Vertices of the ground polyline (every feature's grid): the envelope's cost grows with them.
MAX_GROUND_POINTS = 200_000
_HALF_SAMPLES = int(4.6 * SAMPLES_PER_WIDTH)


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
    """

    features: tuple[Feature, ...] = ()
    name: str = "flat"
    route: tuple[float, float] | None = None
    profile: Profile | None = None
    smoothing: float = DEFAULT_SMOOTHING
    _cache: dict = field(default_factory=dict, compare=False, repr=False, hash=False)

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
                   exact: bool = False) -> Any:
        """The path of a wheel centre of ``radius`` over the ground in ``x_range``
        (:mod:`rover_opt.ground.path`): the offset path where a wheel follows bumps, else the
        envelope, smoothed (``exact=False``) or with exact kinks. Built once per arguments."""
        from rover_opt.ground.envelope import Envelope
        from rover_opt.ground.path import EnvelopePath, OffsetPath

        key = ("path", float(radius), tuple(map(float, x_range)), bool(exact))
        if key not in self._cache:
            if self.smooth and not self.unfollowable_ranges(radius, x_range):
                self._cache[key] = OffsetPath(self)
            else:
                env_key = ("envelope", float(radius), tuple(map(float, x_range)))
                if env_key not in self._cache:
                    xv, yv = self.polyline(*x_range)
                    self._cache[env_key] = Envelope(xv, yv, radius)
                self._cache[key] = EnvelopePath(self._cache[env_key], self.smoothing, exact)
        return self._cache[key]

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
        t = np.arange(-_HALF_SAMPLES, _HALF_SAMPLES + 1) / SAMPLES_PER_WIDTH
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


def reference_bump(r: float = 0.10) -> Terrain:
    """The paper's bump, h = w = 2.25·r, centred at x = 0."""
    return Terrain(features=(Bump(2.25 * r, 2.25 * r, 0.0),), name="bump")


FEATURE_KEYS = {
    "bump": ({"type", "height", "width", "centre"}, ("height", "width")),
    "step": ({"type", "height", "at", "corner_radius"}, ("height", "at")),
    "ramp": ({"type", "from", "to", "height"}, ("from", "to", "height")),
    "sine": ({"type", "amplitude", "wavelength", "from", "to"},
             ("amplitude", "wavelength", "from", "to")),
    "rough": ({"type", "from", "to", "class", "rms", "correlation_length", "seed",
               "min_wavelength"}, ("from", "to", "seed")),
}


def _feature(source: str, key: str, f: dict) -> Feature:
    if "type" not in f:
        raise ConfigError(source, key + ".type", f"missing; allowed: {', '.join(FEATURE_TYPES)}")
    typ = f.get("type")
    if not isinstance(typ, str) or typ not in FEATURE_TYPES:
        raise ConfigError(source, key + ".type",
                          f"unknown {brief(typ)}; allowed: {', '.join(FEATURE_TYPES)}")
    allowed, required = FEATURE_KEYS[typ]
    keys(source, key, f, allowed, required)

    def num(k: str, lo: float, hi: float, default: Any = None, **kw: Any) -> float:
        return number(source, f"{key}.{k}", f.get(k, default), lo=lo, hi=hi, unit="m", **kw)

    H, X = MAX_FEATURE_HEIGHT, MAX_ABS_X
    if typ == "bump":
        w = f["width"]
        if isinstance(w, (int, float)) and not isinstance(w, bool) and w <= 0:
            raise ConfigError(source, key + ".width", f"must be > 0, got {w:g}")
        return Bump(num("height", -H, H), num("width", MIN_FEATURE_WIDTH, MAX_FEATURE_WIDTH),
                    num("centre", -X, X, 0.0))
    if typ in ("ramp", "sine", "rough"):
        a, b = num("from", -X, X), num("to", -X, X)
        if b <= a:
            raise ConfigError(source, key + ".to", f"must be greater than from ({a:g} m), "
                              f"got {b:g}")
        if b - a > MAX_ROUTE_LENGTH:
            raise ConfigError(source, key + ".to", f"the feature is {b - a:g} m long; at most "
                              f"{MAX_ROUTE_LENGTH:g} m")
    if typ == "step":
        h = num("height", -H, H)
        if h == 0:
            raise ConfigError(source, key + ".height", "must not be 0 (a step up is > 0, "
                              "down < 0)")
        rho = num("corner_radius", 0.0, H, 0.0)
        if rho > abs(h):
            raise ConfigError(source, key + ".corner_radius", f"must be <= |height| "
                              f"({abs(h):g} m): a corner cannot be rounder than the step is "
                              f"high, got {rho:g}")
        return Step(h, num("at", -X, X), rho)
    if typ == "ramp":
        return Ramp(a, b, num("height", -H, H))
    if typ == "sine":
        return Sine(num("amplitude", -H, H), num("wavelength", MIN_WAVELENGTH,
                                                 MAX_FEATURE_WIDTH), a, b)
    seed = integer(source, key + ".seed", f["seed"], lo=0, hi=2**32 - 1)
    lmin = num("min_wavelength", MIN_WAVELENGTH, MAX_FEATURE_WIDTH, 0.05)
    if lmin >= 0.5 * (b - a):
        raise ConfigError(source, key + ".min_wavelength", f"must be below half the stretch "
                          f"({0.5 * (b - a):g} m: rough ground needs waves shorter than the "
                          f"stretch), got {lmin:g}")
    has_class, has_rms = "class" in f, "rms" in f or "correlation_length" in f
    if has_class == has_rms:
        raise ConfigError(source, key, "give either class (ISO 8608: A to H) or rms with "
                          "correlation_length")
    if has_class:
        c = f["class"]
        if not isinstance(c, str) or c.upper() not in ISO_CLASSES or len(c) != 1:
            raise ConfigError(source, key + ".class", f"unknown ISO 8608 class {brief(c)}; "
                              f"allowed: {', '.join(ISO_CLASSES)}")
        return Rough(a, b, seed, iso_class=c.upper(), min_wavelength=lmin)
    for k in ("rms", "correlation_length"):
        if k not in f:
            raise ConfigError(source, f"{key}.{k}", "missing (rms and correlation_length go "
                              "together)")
    rms = num("rms", 0.0, H, positive=False)
    ell = num("correlation_length", MIN_WAVELENGTH, MAX_FEATURE_WIDTH)
    return Rough(a, b, seed, rms=rms, correlation_length=ell, min_wavelength=lmin)


def _grid_size(f: Feature) -> int:
    """How many ground vertices a feature adds (its grid), without building it."""
    from rover_opt.ground.features import ROUGH_SAMPLES_PER_WAVELENGTH, SAMPLES_PER_WAVELENGTH

    if isinstance(f, Sine):
        return int((f.end - f.start) / f.wavelength * SAMPLES_PER_WAVELENGTH) + 1
    if isinstance(f, Rough):
        return int((f.end - f.start) / f.min_wavelength * ROUGH_SAMPLES_PER_WAVELENGTH) + 1
    return 2 * _HALF_SAMPLES + 1 if isinstance(f, Bump) else 70


def load_profile(path: str | Path) -> Profile:
    """Read a measured profile: a CSV of x, y in m (an optional header line ``x,y``), x
    non-decreasing, at most two rows at one x (a vertical wall).

    Raises
    ------
    ConfigError
        Naming the CSV file, and the row (1-based, header included) at fault or ``<file>``
        when it cannot be read.
    """
    from rover_opt.core.config import read_text

    p = Path(path)
    # 20 MB: 200,000 rows of two numbers with room for digits.
    text = read_text(p, 20_000_000, f"a profile has at most {MAX_PROFILE_POINTS} rows")
    xs, ys = [], []
    src = str(p)
    for i, line in enumerate(text.splitlines(), start=1):
        cells = [c.strip() for c in line.replace(";", ",").split(",")] if "," in line or ";" \
            in line else line.split()
        if not cells or cells == [""] or line.lstrip().startswith("#"):
            continue
        if len(cells) != 2:
            raise ConfigError(src, f"row {i}", f"must have 2 columns (x, y in m), got "
                              f"{len(cells)}")
        try:
            x, y = float(cells[0]), float(cells[1])
        except ValueError:
            if not xs and i == 1 or (not xs and all(c.isidentifier() for c in cells)):
                continue  # a header
            raise ConfigError(src, f"row {i}", f"not numbers: {brief(line, 40)}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ConfigError(src, f"row {i}", f"must be finite numbers, got {brief(line, 40)}")
        if abs(x) > MAX_ABS_X or abs(y) > MAX_FEATURE_HEIGHT:
            raise ConfigError(src, f"row {i}", f"|x| must be <= {MAX_ABS_X:g} m and |y| <= "
                              f"{MAX_FEATURE_HEIGHT:g} m, got {x:g}, {y:g}")
        if xs and x < xs[-1]:
            raise ConfigError(src, f"row {i}", f"x must not decrease (x = {x:g} m after "
                              f"{xs[-1]:g} m); the profile is y(x), with walls as two rows at "
                              "one x")
        if len(xs) >= 2 and x == xs[-1] == xs[-2]:
            raise ConfigError(src, f"row {i}", f"three rows at x = {x:g} m; a wall is two rows "
                              "with the same x")
        xs.append(x)
        ys.append(y)
        if len(xs) > MAX_PROFILE_POINTS:
            raise ConfigError(src, f"row {i}", f"more than {MAX_PROFILE_POINTS} points")
    if len(xs) < 2:
        raise ConfigError(src, "<file>", f"has {len(xs)} point(s); a profile needs at least 2 "
                          "rows x, y (m)")
    if xs[-1] - xs[0] > 2 * MAX_ROUTE_LENGTH:
        raise ConfigError(src, "<file>", f"spans {xs[-1] - xs[0]:g} m; at most "
                          f"{2 * MAX_ROUTE_LENGTH:g} m")
    return Profile(tuple(xs), tuple(ys))


def terrain_from_dict(data: Any, source: str = "<dict>", base: Path | None = None) -> Terrain:
    """Build a :class:`Terrain` from a mapping (the YAML ``terrain`` document).

    Keys: ``name`` (str), ``features`` (list of ``{type: bump|step|ramp|sine|rough, ...}``, m;
    see docs/model.md §11), ``profile`` (``{file: ground.csv}``, relative to ``base``),
    ``smoothing`` (m, default 1 mm), ``route`` (optional ``{start, end}``: reference wheel
    position, m).

    Raises
    ------
    ConfigError
        For unknown or missing keys, non-numbers, and values beyond the limits of this module:
        |height| ≤ ``MAX_FEATURE_HEIGHT``, width in [``MIN_FEATURE_WIDTH``,
        ``MAX_FEATURE_WIDTH``], |centre|, |route.start|, |route.end| ≤ ``MAX_ABS_X``, at most
        ``MAX_FEATURES`` features and a route at most ``MAX_ROUTE_LENGTH`` long.
    """
    d = mapping(source, "<top>", data)
    keys(source, "", d, {"name", "features", "route", "profile", "smoothing"})
    name = label(source, "name", d.get("name", "terrain"))
    raw = d.get("features", []) or []
    if not isinstance(raw, list):
        raise ConfigError(source, "features", "must be a list")
    sequence(source, "features", raw, MAX_FEATURES)
    feats = [_feature(source, f"features[{i}]", mapping(source, f"features[{i}]", f))
             for i, f in enumerate(raw)]
    total = 0
    for i, f in enumerate(feats):
        total += _grid_size(f)
        if total > MAX_GROUND_POINTS:
            raise ConfigError(source, f"features[{i}]", f"the ground would have more than "
                              f"{MAX_GROUND_POINTS} vertices (this feature: {_grid_size(f)}); "
                              "a sine or rough stretch that long needs a longer (min_)wavelength")
    profile = None
    if d.get("profile") is not None:
        pr = mapping(source, "profile", d["profile"])
        keys(source, "profile", pr, {"file"}, ("file",))
        f = pr["file"]
        if not isinstance(f, str) or not f:
            raise ConfigError(source, "profile.file", f"must be a file name, got {brief(f)}")
        path = Path(f)
        if not path.is_absolute() and base is not None:
            path = base / path
        profile = load_profile(path)
        if total + len(profile.x) > MAX_GROUND_POINTS:
            raise ConfigError(source, "profile.file", f"the profile's {len(profile.x)} rows and "
                              f"the features' {total} vertices exceed {MAX_GROUND_POINTS}")
    smoothing = number(source, "smoothing", d.get("smoothing", DEFAULT_SMOOTHING), lo=1e-6,
                       hi=0.05, unit="m")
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
    return Terrain(features=tuple(feats), name=name, route=route, profile=profile,
                   smoothing=smoothing)


def load_terrain(path: str | Path) -> Terrain:
    """Load a terrain YAML file (a profile CSV it names is read relative to it)."""
    return terrain_from_dict(read_yaml(path), str(path), Path(path).parent)
