"""Shared checks for configuration files: each failure is a ConfigError naming file and key."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import yaml

from .errors import ConfigError


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file, turning a missing file or bad syntax into a ConfigError."""
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(str(path), "<file>", "file not found") from None
    except yaml.YAMLError as e:
        first = str(e).splitlines()[0]
        raise ConfigError(str(path), "<file>", f"not valid YAML ({first})") from None


def number(src: str, key: str, v: Any, positive: bool = False, nonneg: bool = False) -> float:
    """A finite float (optionally > 0 or >= 0), else a ConfigError."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(src, key, f"must be a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ConfigError(src, key, f"must be a finite number, got {v!r}")
    if positive and x <= 0:
        raise ConfigError(src, key, f"must be > 0, got {x:g}")
    if nonneg and x < 0:
        raise ConfigError(src, key, f"must be >= 0, got {x:g}")
    return x


def mapping(src: str, key: str, v: Any) -> dict:
    """``v`` if it is a mapping, else a ConfigError."""
    if not isinstance(v, dict):
        raise ConfigError(src, key, f"must be a mapping, got {type(v).__name__}")
    return v


def keys(src: str, key: str, d: dict, allowed: set[str], required: tuple[str, ...] = ()) -> None:
    """Reject unknown keys and report missing ones, naming the dotted key."""
    for k in d:
        if k not in allowed:
            raise ConfigError(src, f"{key}.{k}" if key else str(k),
                              f"unknown key; allowed: {', '.join(sorted(allowed))}")
    for k in required:
        if k not in d:
            raise ConfigError(src, f"{key}.{k}" if key else k, "missing")
