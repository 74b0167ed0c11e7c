"""Ground features summed onto flat ground (docs/model.md §2, §11).

Each feature gives its height numerically on any abscissas (``values``, with the left or right
limit at a jump), the abscissas where its value or slope jumps (``breaks``), and a grid that
resolves its shape (``grid``). The Gaussian bump is also analytic (``y``, a CasADi expression):
a terrain made of bumps alone keeps the exact offset path of docs/model.md §2. Everything else
goes through the envelope pre-processor (:mod:`rover_opt.ground.envelope`) on a polyline of
the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

# Bumps are sampled on their own grid: centre ± k·width/SAMPLES_PER_WIDTH over ±4.6 widths,
# which resolves a Gaussian's curvature for any width.
SAMPLES_PER_WIDTH = 200
BUMP_HALF_SAMPLES = int(4.6 * SAMPLES_PER_WIDTH)  # grid points either side of a centre
SAMPLES_PER_WAVELENGTH = 200
ROUGH_SAMPLES_PER_WAVELENGTH = 20  # of the shortest wavelength
ARC_SAMPLES = 64  # per rounded step corner

# ISO 8608 road classes: geometric mean of the displacement PSD G_d(n0) at n0 = 0.1 cycle/m,
# m³ (classes A..H, each a factor 4 apart), with waviness 2: G_d(n) = G_d(n0)·(n/n0)^-2.
ISO_CLASSES = {c: 16e-6 * 4.0**i for i, c in enumerate("ABCDEFGH")}
ISO_N0 = 0.1
ROUGH_HARMONICS = 400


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
    smooth = True

    def y(self, x: Any) -> Any:
        return self.height * ca.exp(-(((x - self.centre) / self.width) ** 2))

    def values(self, x: np.ndarray, side: int = 1) -> np.ndarray:
        return self.height * np.exp(-(((x - self.centre) / self.width) ** 2))

    @property
    def support(self) -> tuple[float, float]:
        """x-range outside which the feature is below 1e-9 of its height."""
        half = 4.6 * self.width  # exp(-4.6²) ≈ 6e-10
        return self.centre - half, self.centre + half

    def breaks(self) -> list[float]:
        return []

    def grid(self) -> np.ndarray:
        t = np.arange(-BUMP_HALF_SAMPLES, BUMP_HALF_SAMPLES + 1) / SAMPLES_PER_WIDTH
        return self.centre + self.width * t


@dataclass(frozen=True)
class Step:
    """A sharp step of ``height`` (up if > 0) at x = ``at``; its convex edge may be rounded.

    Up: 0 before ``at``, a wall at ``at`` to ``height − ρ``, a quarter circle of radius ρ to
    ``height`` at ``at + ρ``. Down: a quarter circle from 0 at ``at − ρ`` to −ρ at ``at``, then
    a wall down to ``height``.
    """

    height: float
    at: float
    corner_radius: float = 0.0
    smooth = False

    def values(self, x: np.ndarray, side: int = 1) -> np.ndarray:
        h, a, rho = self.height, self.at, self.corner_radius
        x = np.asarray(x, dtype=float)
        past = x > a if side < 0 else x >= a
        if h > 0:
            out = np.where(past, h - rho, 0.0)
            arc = (x >= a) & (x <= a + rho) if rho > 0 else np.zeros_like(past)
            if rho > 0:
                d = np.clip(x - a - rho, -rho, 0.0)
                out = np.where(arc & past, h - rho + np.sqrt(np.maximum(rho**2 - d**2, 0)), out)
            return np.where(x > a + rho, h, out)
        out = np.where(past, h, 0.0)
        if rho > 0:
            arc = (x >= a - rho) & ~past
            d = np.clip(x - a + rho, 0.0, rho)
            out = np.where(arc, -rho + np.sqrt(np.maximum(rho**2 - d**2, 0)), out)
        return out

    @property
    def support(self) -> tuple[float, float]:
        rho = self.corner_radius
        return (self.at, self.at + rho) if self.height > 0 else (self.at - rho, self.at)

    def breaks(self) -> list[float]:
        return sorted(set(self.support))

    def jumps(self) -> list[float]:
        return [] if self.corner_radius >= abs(self.height) else [self.at]

    def grid(self) -> np.ndarray:
        if self.corner_radius <= 0:
            return np.array(self.support)
        lo, hi = self.support
        # Cosine spacing: the arc's vertical end is resolved as finely as its flat end.
        t = 0.5 * (1 - np.cos(np.linspace(0, math.pi, ARC_SAMPLES + 1)))
        return lo + (hi - lo) * t


class _Stretch:
    """A feature that lives on [start, end] with breaks at both ends."""

    start: float
    end: float

    @property
    def support(self) -> tuple[float, float]:
        return self.start, self.end

    def breaks(self) -> list[float]:
        return [self.start, self.end]

    def jumps(self) -> list[float]:
        return []


@dataclass(frozen=True)
class Ramp(_Stretch):
    """A straight slope from 0 at ``start`` to ``height`` at ``end`` (and ``height`` after)."""

    start: float
    end: float
    height: float
    smooth = False

    def values(self, x: np.ndarray, side: int = 1) -> np.ndarray:
        t = np.clip((np.asarray(x, dtype=float) - self.start) / (self.end - self.start), 0, 1)
        return self.height * t

    def grid(self) -> np.ndarray:
        return np.array([self.start, self.end])


@dataclass(frozen=True)
class Sine(_Stretch):
    """``amplitude``·sin(2π(x − start)/``wavelength``) between ``start`` and ``end``, 0
    elsewhere (a jump at ``end`` unless the stretch is a whole number of half waves)."""

    amplitude: float
    wavelength: float
    start: float
    end: float
    smooth = False

    def _raw(self, x: np.ndarray) -> np.ndarray:
        return self.amplitude * np.sin(2 * math.pi * (x - self.start) / self.wavelength)

    def values(self, x: np.ndarray, side: int = 1) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        inside = (x >= self.start) & ((x < self.end) if side > 0 else (x <= self.end))
        return np.where(inside, self._raw(x), 0.0)

    def jumps(self) -> list[float]:
        return [self.end] if abs(self._raw(np.array(self.end))) > 1e-12 else []

    def grid(self) -> np.ndarray:
        n = max(2, int(math.ceil((self.end - self.start) / self.wavelength
                                 * SAMPLES_PER_WAVELENGTH)) + 1)
        return np.linspace(self.start, self.end, n)


@dataclass(frozen=True)
class Rough(_Stretch):
    """Random ground between ``start`` and ``end``: a sum of harmonics with random phases
    (seeded) whose displacement PSD is an ISO 8608 class, or a Gaussian correlation of a given
    RMS and correlation length. Wavelengths from the stretch length down to
    ``min_wavelength``; the linear trend between the ends is removed so that the stretch
    joins the ground around it (kinks at its ends). With ``rms`` the profile is scaled to have
    exactly that RMS over the stretch."""

    start: float
    end: float
    seed: int
    iso_class: str | None = None
    rms: float | None = None
    correlation_length: float | None = None
    min_wavelength: float = 0.05
    smooth = False

    def _harmonics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        length = self.end - self.start
        n_lo, n_hi = 1.0 / length, 1.0 / self.min_wavelength
        n = np.linspace(n_lo, n_hi, ROUGH_HARMONICS)
        dn = n[1] - n[0] if len(n) > 1 else n_lo
        if self.iso_class is not None:
            G = ISO_CLASSES[self.iso_class] * (n / ISO_N0) ** -2
        else:
            ell = float(self.correlation_length)
            # One-sided PSD (cycles/m) of R(τ) = σ²·exp(−(τ/ℓ)²).
            G = 2 * ell * math.sqrt(math.pi) * np.exp(-((math.pi * n * ell) ** 2))
        amp = np.sqrt(2 * G * dn)
        phase = np.random.default_rng(self.seed).uniform(0, 2 * math.pi, len(n))
        return n, amp, phase

    def _raw(self, x: np.ndarray) -> np.ndarray:
        n, amp, phase = self._harmonics()
        out = np.zeros_like(x, dtype=float)
        for k0 in range(0, len(n), 50):  # bounded memory for long grids
            sl = slice(k0, k0 + 50)
            out += (amp[sl, None] * np.cos(2 * math.pi * n[sl, None] * (x - self.start)
                                          + phase[sl, None])).sum(axis=0)
        return out

    def _profile(self, x: np.ndarray) -> np.ndarray:
        ends = self._raw(np.array([self.start, self.end]))
        t = (x - self.start) / (self.end - self.start)
        y = self._raw(x) - (ends[0] + t * (ends[1] - ends[0]))
        if self.rms is not None:
            g = self.grid()
            yg = self._raw(g) - (ends[0] + (g - self.start) / (self.end - self.start)
                                 * (ends[1] - ends[0]))
            cur = float(np.sqrt(np.mean(yg**2)))
            y = y * (self.rms / cur if cur > 0 else 0.0)
        return y

    def values(self, x: np.ndarray, side: int = 1) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        inside = (x >= self.start) & (x <= self.end)
        out = np.zeros_like(x)
        if inside.any():
            out[inside] = self._profile(x[inside])
        return out

    def grid(self) -> np.ndarray:
        n = int(math.ceil((self.end - self.start) / self.min_wavelength
                          * ROUGH_SAMPLES_PER_WAVELENGTH)) + 1
        return np.linspace(self.start, self.end, max(n, 2))


@dataclass(frozen=True)
class Profile:
    """A measured profile: points (x, y) in m, x non-decreasing; two points with the same x
    are a vertical wall. Linear between points, flat at the end heights beyond them."""

    x: tuple[float, ...]
    y: tuple[float, ...]
    smooth = False

    def values(self, x: np.ndarray, side: int = 1) -> np.ndarray:
        xs, ys = np.asarray(self.x), np.asarray(self.y)
        x = np.asarray(x, dtype=float)
        # Right limit: the segment after the last point at x; left: before the first one, so
        # a wall (two points at one x) gives its lower and upper end from the two sides.
        i = np.searchsorted(xs, x, "right" if side > 0 else "left")
        i = np.clip(i, 1, len(xs) - 1)
        x0, x1, y0, y1 = xs[i - 1], xs[i], ys[i - 1], ys[i]
        dx = np.where(x1 > x0, x1 - x0, 1.0)
        t = np.clip((x - x0) / dx, 0.0, 1.0)
        out = y0 + t * (y1 - y0)
        out = np.where(x1 > x0, out, np.where(side > 0, y1, y0))
        out = np.where(x < xs[0], ys[0], out)
        return np.where(x > xs[-1], ys[-1], out)

    @property
    def support(self) -> tuple[float, float]:
        return self.x[0], self.x[-1]

    def breaks(self) -> list[float]:
        return list(self.x)

    def jumps(self) -> list[float]:
        xs = np.asarray(self.x)
        return sorted(set(xs[1:][np.diff(xs) == 0].tolist()))

    def grid(self) -> np.ndarray:
        return np.asarray(self.x)


Feature = Bump | Step | Ramp | Sine | Rough | Profile

__all__ = ["Bump", "Feature", "ISO_CLASSES", "Profile", "Ramp", "Rough", "Sine", "Step"]
