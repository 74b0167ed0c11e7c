"""Terrain files: the YAML ``terrain`` document, checked key by key, and the CSV of a measured
profile it may name, read into a :class:`~rover_opt.ground.terrain.Terrain` (docs/model.md
§2, §11.1).

Every value is bounded by the limits of a terrain (``MAX_*`` of
:mod:`rover_opt.ground.terrain`); a bad one is a :class:`~rover_opt.core.errors.ConfigError`
naming the file and the dotted key (or the CSV row).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

from rover_opt.core.config import (
    brief,
    expect_kind,
    integer,
    keys,
    label,
    mapping,
    number,
    read_text,
    read_yaml,
    sequence,
)
from rover_opt.core.errors import ConfigError
from rover_opt.ground.features import (
    BUMP_HALF_SAMPLES,
    ISO_CLASSES,
    ROUGH_SAMPLES_PER_WAVELENGTH,
    SAMPLES_PER_WAVELENGTH,
    Bump,
    Feature,
    Profile,
    Ramp,
    Rough,
    Sine,
    Step,
)
from rover_opt.ground.soil import Soil, soil_spec
from rover_opt.ground.terrain import (
    DEFAULT_SMOOTHING,
    MAX_ABS_X,
    MAX_FEATURE_HEIGHT,
    MAX_FEATURE_WIDTH,
    MAX_FEATURES,
    MAX_GROUND_POINTS,
    MAX_PROFILE_POINTS,
    MAX_ROUTE_LENGTH,
    MIN_FEATURE_WIDTH,
    MIN_WAVELENGTH,
    Terrain,
)

FEATURE_TYPES = ("bump", "step", "ramp", "sine", "rough")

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
    if isinstance(f, Sine):
        return int((f.end - f.start) / f.wavelength * SAMPLES_PER_WAVELENGTH) + 1
    if isinstance(f, Rough):
        return int((f.end - f.start) / f.min_wavelength * ROUGH_SAMPLES_PER_WAVELENGTH) + 1
    return 2 * BUMP_HALF_SAMPLES + 1 if isinstance(f, Bump) else 70


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def load_profile(path: str | Path) -> Profile:
    """Read a measured profile: a CSV of x, y in m (an optional header line ``x,y``), x
    non-decreasing, at most two rows at one x (a vertical wall).

    Raises
    ------
    ConfigError
        Naming the CSV file, and the row (1-based, header included) at fault or ``<file>``
        when it cannot be read.
    """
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
            # A header has no number in it: '0.0,0.O' is a mistyped first row, not one.
            if not xs and not ys and not any(_is_number(c) for c in cells):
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


#: The lengths of each feature type, which may be written in wheel radii (docs/model.md §2).
FEATURE_LENGTHS = {
    "bump": ("height", "width", "centre"),
    "step": ("height", "at", "corner_radius"),
    "ramp": ("from", "to", "height"),
    "sine": ("amplitude", "wavelength", "from", "to"),
    "rough": ("from", "to", "rms", "correlation_length", "min_wavelength"),
}
UNITS = ("m", "r")
_WITH_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(m|r)\s*$")


def _lengths_of(typ: Any) -> tuple[str, ...]:
    """The length keys of a feature type (none for a type that is not one: its own check
    says so)."""
    return FEATURE_LENGTHS.get(typ, ()) if isinstance(typ, str) else ()


def _in_metres(d: dict, source: str, wheel_radius: float | None) -> dict:
    """``d`` with every length in metres: a plain number is in the file's ``units`` (m by
    default; r: wheel radii), a text ``'1.5 r'`` or ``'0.2 m'`` in its own unit.

    Raises
    ------
    ConfigError
        An unknown ``units``, a length text that is not a number and a unit, ``units: r`` with
        a measured profile (it is in metres), or a length in wheel radii and no wheel radius
        (a terrain in wheel radii needs the rover it is built for).
    """
    units = d.get("units", "m")
    if units not in UNITS:
        raise ConfigError(source, "units", f"unknown {brief(units)}; allowed: m (metres, the "
                          "default) or r (wheel radii of the rover on it)")
    if units == "r" and d.get("profile") is not None:
        raise ConfigError(source, "units", "a measured profile is in metres: with profile: "
                          "the units must be m (a feature's length may still be '1.0 r')")

    def length(key: str, v: Any) -> Any:
        unit = units
        if isinstance(v, str):
            m = _WITH_UNIT.match(v)
            if m is None:
                raise ConfigError(source, key, f"must be a length: a number ({units}) or a "
                                  f"number and its unit, e.g. '1.5 r' (wheel radii) or '0.15 m',"
                                  f" got {brief(v)}")
            v, unit = float(m.group(1)), m.group(2)
        if unit == "m" or isinstance(v, bool) or not isinstance(v, (int, float)):
            return v  # metres, or not a number: the key's own check says so
        if wheel_radius is None:
            raise ConfigError(source, key, "is in wheel radii (r), and this terrain is read "
                              "without a rover: give the rover it is for (e.g. rover-opt check "
                              f"{source} --rover ROVER.yaml), or write it in metres")
        return v * wheel_radius

    out = dict(d)
    out.pop("units", None)
    if isinstance(d.get("features"), list):
        out["features"] = [
            {**f, **{k: length(f"features[{i}].{k}", f[k])
                     for k in _lengths_of(f.get("type")) if k in f}}
            if isinstance(f, dict) else f for i, f in enumerate(d["features"])]
    if isinstance(d.get("route"), dict):
        out["route"] = {k: length(f"route.{k}", v) if k in ("start", "end") else v
                        for k, v in d["route"].items()}
    if isinstance(d.get("soil_patches"), list):
        out["soil_patches"] = [
            {**p, **{k: length(f"soil_patches[{i}].{k}", p[k]) for k in ("from", "to")
                     if k in p}} if isinstance(p, dict) else p
            for i, p in enumerate(d["soil_patches"])]
    if "smoothing" in d:
        out["smoothing"] = length("smoothing", d["smoothing"])
    return out


def terrain_from_dict(data: Any, source: str = "<dict>", base: Path | None = None,
                      wheel_radius: float | None = None) -> Terrain:
    """Build a :class:`Terrain` from a mapping (the YAML ``terrain`` document).

    Keys: ``name`` (str), ``features`` (list of ``{type: bump|step|ramp|sine|rough, ...}``, m;
    see docs/model.md §11), ``profile`` (``{file: ground.csv}``, relative to ``base``),
    ``smoothing`` (m, default 1 mm), ``route`` (optional ``{start, end}``: reference wheel
    position, m), ``soil`` (a preset's name or a mapping, docs/model.md §18) and
    ``soil_patches`` (``[{from, to, soil}]``, m). Lengths may be in wheel radii: ``units: r``
    for every plain number, or a text such as ``'2.25 r'`` for one; they are multiplied by
    ``wheel_radius`` (m), the radius of the rover the terrain is built for.

    Raises
    ------
    ConfigError
        For unknown or missing keys, non-numbers, and values beyond the limits of a terrain
        (:mod:`rover_opt.ground.terrain`):
        |height| ≤ ``MAX_FEATURE_HEIGHT``, width in [``MIN_FEATURE_WIDTH``,
        ``MAX_FEATURE_WIDTH``], |centre|, |route.start|, |route.end| ≤ ``MAX_ABS_X``, at most
        ``MAX_FEATURES`` features and a route at most ``MAX_ROUTE_LENGTH`` long.
    """
    d = mapping(source, "<top>", data)
    expect_kind(source, d, "terrain")
    keys(source, "", d, {"name", "features", "route", "profile", "smoothing", "soil",
                         "soil_patches", "units"})
    d = _in_metres(d, source, wheel_radius)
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
    soil = soil_spec(d["soil"], source, "soil") if d.get("soil") is not None else None
    return Terrain(features=tuple(feats), name=name, route=route, profile=profile,
                   smoothing=smoothing, soil=soil, soil_patches=_patches(source, d),
                   source=source)


def _patches(source: str, d: dict) -> tuple[tuple[float, float, Soil], ...]:
    """``soil_patches: [{from, to, soil}]``: stretches of the ground abscissa (m) with their
    own soil (a preset's name or a mapping)."""
    raw = d.get("soil_patches") or []
    if not isinstance(raw, list):
        raise ConfigError(source, "soil_patches", "must be a list of {from, to, soil}")
    sequence(source, "soil_patches", raw, MAX_FEATURES)
    out = []
    for i, p in enumerate(raw):
        key = f"soil_patches[{i}]"
        p = mapping(source, key, p)
        keys(source, key, p, {"from", "to", "soil"}, ("from", "to", "soil"))
        lo, hi = (number(source, f"{key}.{k}", p[k], lo=-MAX_ABS_X, hi=MAX_ABS_X, unit="m")
                  for k in ("from", "to"))
        if hi <= lo:
            raise ConfigError(source, f"{key}.to", f"must be greater than from ({lo:g} m), "
                              f"got {hi:g} m")
        out.append((lo, hi, soil_spec(p["soil"], source, f"{key}.soil")))
    return tuple(out)


def load_terrain(path: str | Path, wheel_radius: float | None = None) -> Terrain:
    """Load a terrain YAML file (a profile CSV it names is read relative to it); lengths in
    wheel radii are multiplied by ``wheel_radius`` (m; None: a terrain in wheel radii is
    refused)."""
    return terrain_from_dict(read_yaml(path), str(path), Path(path).parent, wheel_radius)


__all__ = ["FEATURE_KEYS", "FEATURE_LENGTHS", "FEATURE_TYPES", "UNITS", "load_profile",
           "load_terrain", "terrain_from_dict"]
