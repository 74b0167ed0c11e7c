"""Wheel-centre paths as CasADi expressions of a path parameter (docs/model.md §2, §11).

Two kinds, one interface ``at(s, r) -> (O, ground point, ê_t, n̂)``:

- :class:`OffsetPath`: O(x) = (x, y_g(x)) + r·n̂(x) on ground the wheel can follow, the parameter
  being the contact abscissa x (exact; r may be a design variable).
- :class:`EnvelopePath`: the exact envelope of the wheel circle (:mod:`rover_opt.ground.envelope`),
  parameterized by arc length, for one wheel radius. Its kinks (two contacts) are written as
  exact hinge terms, so that the *exact* path keeps its one-sided tangents; the rest is a cubic
  spline through the exact samples. The *smoothed* path replaces each hinge by its Gaussian
  blur, of a width that keeps the path within ``smoothing`` of the exact one (twice
  differentiable, for the Kane terms, the NLP and forward runs).

The parameter of an envelope path is σ = X_start + arc length, X_start the centre abscissa at
the path's start: on flat ground before any feature σ equals the contact abscissa.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.errors import ConfigError
from rover_opt.core.util import raise_if_interrupted
from rover_opt.ground.envelope import Envelope

SPLINE_STEP = 5e-4      # m of arc length between spline samples (finer for narrow blurs)
# Spline samples of one path. CasADi's B-spline fit costs ~n² (160,000 samples: 3 s, 2 million:
# never seen to finish), so a path asking for more is built coarser (a long route, a finely
# measured profile) or refused (a blur too narrow for its length).
MAX_SAMPLES = 200_000
SAMPLES_PER_BLUR = 3.5  # samples per width of the narrowest blurred kink
HINGE_ANGLE = 0.01      # rad: kinks turning more than this are exact hinges
_SQRT2 = math.sqrt(2.0)
_INV_SQRT2PI = 1.0 / math.sqrt(2.0 * math.pi)


class OffsetPath:
    """O(x) = (x, y_g(x)) + r·n̂(x) of a smooth terrain (``terrain.y`` analytic)."""

    def __init__(self, terrain: Any):
        self.terrain = terrain

    def at(self, s: Any, r: Any) -> tuple[Any, Any, Any, Any]:
        O, et, n = self.terrain.offset_path(s, r)
        g, _, _ = self.terrain.frame(s)
        return O, g, et, n

    def from_abscissa(self, x: float) -> float:
        """The parameter of the point whose centre abscissa is ``x`` on flat ground (here: x)."""
        return float(x)


@dataclass(frozen=True)
class Departure:
    """Largest distance of the smoothed path from the exact one: ``distance`` (m) at centre
    abscissa ``x`` (m) and parameter ``s``."""

    distance: float
    x: float
    s: float


class EnvelopePath:
    """The envelope path of one wheel radius, exact or smoothed.

    Parameters
    ----------
    envelope : Envelope
    smoothing : float
        Largest allowed distance of the smoothed path from the exact one, m.
    exact : bool
        Exact hinges (one-sided tangents at kinks: quasi-static use only) or smoothed ones.
    source : str
        The terrain file, named when the smoothing asks for more samples than can be fitted.
    corners : ndarray, optional
        Abscissas of the ground's breaks (m). Given, a kink in a concave vertex elsewhere that
        turns no faster than a curve of radius r is the polyline's sampling of smooth ground
        (:meth:`Envelope.sampled_corner`), not a kink; by default every kink is one.
    """

    def __init__(self, envelope: Envelope, smoothing: float = 1e-3, exact: bool = False,
                 source: str = "<terrain>", corners: np.ndarray | None = None):
        self.envelope, self.exact, self.smoothing = envelope, exact, float(smoothing)
        self.r = envelope.r
        x_start = float(envelope.pieces[0].x0)
        hinges = [k for k in envelope.kinks if abs(k.angle) > HINGE_ANGLE and (
            corners is None or not envelope.sampled_corner(k, corners))]
        self.kinks = tuple(hinges)
        self.s_kink = np.array([k.sigma + x_start for k in hinges])
        self.d1 = np.array([np.subtract(k.t_out, k.t_in) for k in hinges]).reshape(-1, 2).T
        self.d2 = np.array([np.subtract(k.k_out, k.k_in) for k in hinges]).reshape(-1, 2).T
        self.d3 = np.array([np.subtract(k.j_out, k.j_in) for k in hinges]).reshape(-1, 2).T
        # Width of each blurred hinge: its departure at the kink is 0.399·|Δt|·w; the largest
        # departure over the whole path is then measured, and the widths narrowed if the
        # blurs of neighbouring kinks add up beyond the smoothing.
        a = _INV_SQRT2PI * np.linalg.norm(self.d1, axis=0)
        # A slight kink needs no wide blur: widths are capped at 4 smoothing lengths (else a
        # 0.6° kink would be blurred over metres and every blur would overlap).
        self.width = np.minimum(self.smoothing / np.maximum(a, 1e-300), 4 * self.smoothing)
        # Each hinge is switched off smoothly (C³) between L1 and L2 past its kink, beyond its
        # blur: the spline then absorbs a smooth bounded part instead of t³ growing over a long
        # route (which cost 1e-4 rad of tangent at the end of 80 m).
        self.L1 = np.maximum(0.02, 8 * self.width)
        self.L2 = self.L1 + 0.04
        # Samples on a uniform grid of arc length (CasADi fits a B-spline to a uniform grid in
        # a fraction of the time it takes on an uneven one), fine enough for every blur.
        total = float(envelope.lengths.sum())
        h = SPLINE_STEP
        # As fine as the ground's own vertices (a measured profile's spacing), too, down to
        # r/1000 (0.1 mm for r = 0.1 m: finer ground detail, such as a needle's grid, shapes the
        # path only on arcs of radius r about its vertices, which that spacing resolves).
        dx = np.diff(envelope.xv)
        dx = dx[dx > 1e-9]
        if len(dx):
            h = min(h, max(float(np.percentile(dx, 10)), self.r / 1000))
        coarse = total / (MAX_SAMPLES - 1)
        if h < coarse:
            logging.getLogger("rover_opt").debug(
                "the wheel-centre path of %.1f m is sampled %.2g mm apart (at most %d samples)",
                total, coarse * 1e3, MAX_SAMPLES)
            h = coarse
        if len(self.width):
            # The blur of the sharpest kink must be resolved: refused where that needs more
            # samples than can be fitted (the smoothing asked for is finer than the route's
            # length allows), with the smallest smoothing that can be. The exact path, sampled
            # alike where it can be, needs no blur.
            need = max(float(self.width.min()) / SAMPLES_PER_BLUR, 0.0 if not exact else coarse)
            if need < coarse:
                n_need = int(math.ceil(total / need)) + 1
                lowest = self.smoothing * coarse / need
                raise ConfigError(source, "smoothing", (
                    f"{self.smoothing:.3g} m rounds the path's sharpest kink over "
                    f"{self.width.min() * 1e3:.3g} mm, which needs {n_need} spline samples "
                    f"along the {total:.3g} m wheel-centre path; at most {MAX_SAMPLES}: give "
                    f"smoothing >= {_round_up(lowest):.2g} m or a shorter route"))
            h = min(h, need)
        n = int(math.ceil(total / h)) + 1
        grid = np.linspace(0.0, total, n)
        sig = grid + x_start
        O = envelope.at(grid)["O"]
        self.sigma, self.O = sig, O
        exact_h = self._hinges_numeric(sig, exact=True)
        rem = O - exact_h
        self.spline = _fit("envelope_path", sig, rem)
        self.departure = Departure(0.0, x_start, x_start)
        if not exact and len(self.s_kink):
            # Where blurs of nearby kinks add up beyond the bound, narrow those kinks only
            # (a sharp step among rough ground keeps its own rounding).
            for it in range(13):
                smooth_h = self._hinges_numeric(sig, exact=False)
                d = np.hypot(*(smooth_h - exact_h))
                if d.max() <= self.smoothing or it == 12:
                    break
                for k in range(len(self.s_kink)):
                    near = np.abs(sig - self.s_kink[k]) <= 4 * self.width[k]
                    loc = float(d[near].max()) if near.any() else 0.0
                    if loc > self.smoothing:
                        self.width[k] *= 0.97 * self.smoothing / loc
            i = int(np.argmax(d))
            self.departure = Departure(float(d[i]), float(O[0, i]), float(sig[i]))
            if self.departure.distance > self.smoothing * 1.001:
                logging.getLogger("rover_opt").warning(
                    "the smoothed wheel-centre path departs %.3g m from the exact one at x = "
                    "%.3f m, beyond the terrain's smoothing %.3g m", self.departure.distance,
                    self.departure.x, self.smoothing)
            # The smoothed path is one spline through its own samples: the NLP's path is then
            # one call, not a sum over every kink.
            O_s = rem + smooth_h
            self.smooth_spline = _fit("smoothed_path", sig, O_s)

    # ---- hinge terms -----------------------------------------------------------------------
    def _hinges_numeric(self, s: np.ndarray, exact: bool) -> np.ndarray:
        """The hinge terms at increasing parameters ``s`` (2 × len(s)), m."""
        out = np.zeros((2, len(s)))
        for k in range(len(self.s_kink)):
            # A hinge is zero before its blur (10 widths: Φ < 1e-23) and after its cutoff L2.
            lo_s, hi_s = self.s_kink[k] - 10 * self.width[k], self.s_kink[k] + self.L2[k]
            sl = slice(int(np.searchsorted(s, lo_s)), int(np.searchsorted(s, hi_s, "right")))
            t = s[sl] - self.s_kink[k]
            if t.size == 0:
                continue
            h1, h2, h3 = _hinge(t, self.width[k], exact, np)
            cut = _cutoff(t, self.L1[k], self.L2[k], np)
            out[:, sl] += (self.d1[:, k:k + 1] * (h1 * cut) + self.d2[:, k:k + 1] * (h2 * cut)
                           + self.d3[:, k:k + 1] * (h3 * cut))
        return out

    def _hinges_symbolic(self, s: Any) -> Any:
        if len(self.s_kink) == 0:
            return ca.DM.zeros(2, 1)
        t = s - ca.DM(self.s_kink)
        h1, h2, h3 = _hinge(t, ca.DM(self.width), self.exact, ca)
        cut = _cutoff(t, ca.DM(self.L1), ca.DM(self.L2), ca)
        h1, h2, h3 = h1 * cut, h2 * cut, h3 * cut
        return (ca.mtimes(ca.DM(self.d1), h1) + ca.mtimes(ca.DM(self.d2), h2)
                + ca.mtimes(ca.DM(self.d3), h3))

    # ---- interface -------------------------------------------------------------------------
    def at(self, s: Any, r: Any = None) -> tuple[Any, Any, Any, Any]:
        """Centre O, contact point, unit tangent ê_t and normal n̂ at parameter ``s``
        (``r`` is ignored: the path belongs to one radius)."""
        if not self.exact and len(self.s_kink):
            O = self.smooth_spline(s)
        else:
            O = self.spline(s) + self._hinges_symbolic(s)
        dO = ca.jacobian(O, s)
        et = dO / ca.norm_2(dO)
        n = ca.vertcat(-et[1], et[0])
        return O, O - self.r * n, et, n

    def from_abscissa(self, x: float) -> float:
        """The first parameter at which the centre reaches abscissa ``x``, m."""
        X = self.O[0]
        i = int(np.searchsorted(np.maximum.accumulate(X), x))
        i = min(max(i, 1), len(X) - 1)
        x0, x1 = X[i - 1], X[i]
        t = 0.0 if x1 <= x0 else (x - x0) / (x1 - x0)
        return float(self.sigma[i - 1] + t * (self.sigma[i] - self.sigma[i - 1]))


def _fit(name: str, grid: np.ndarray, values: np.ndarray) -> ca.Function:
    """CasADi's cubic B-spline through ``values`` (2 × n) on ``grid``, fitted in a worker thread
    (CasADi lets go of the GIL meanwhile): a Ctrl-C reaches the main thread at once instead of
    being swallowed by the fit's own interrupt check, which ignored it for minutes."""
    args = (name, "bspline", [grid.tolist()], values.T.ravel().tolist())
    if threading.current_thread() is not threading.main_thread():
        return ca.interpolant(*args)
    out: dict[str, Any] = {}

    def run() -> None:
        try:
            out["f"] = ca.interpolant(*args)
        except BaseException as e:  # handed to the caller below
            out["e"] = e

    worker = threading.Thread(target=run, name=f"fit {name}", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(0.05)  # a Ctrl-C raises here; the fit finishes unseen in the background
    raise_if_interrupted()
    if "e" in out:
        raise out["e"]
    return out["f"]


def _round_up(v: float) -> float:
    """``v`` rounded up to two significant digits."""
    e = 10 ** (math.floor(math.log10(v)) - 1)
    return math.ceil(v / e - 1e-9) * e


def _cutoff(t: Any, L1: Any, L2: Any, lib: Any) -> Any:
    """1 up to L1, 0 from L2, between them 1 − P(x) with the C³ smoothstep
    P(x) = x⁴(35 − 84x + 70x² − 20x³)."""
    clip = (lambda v: ca.fmin(ca.fmax(v, 0), 1)) if lib is ca else (lambda v: np.clip(v, 0, 1))
    x = clip((t - L1) / (L2 - L1))
    return 1 - x**4 * (35 - 84 * x + 70 * x**2 - 20 * x**3)


def _hinge(t: Any, w: Any, exact: bool, lib: Any) -> tuple[Any, Any, Any]:
    """t₊, ½t₊² and t₊³/6 (the jumps of the path's first three derivatives at a kink, so that
    the rest is smooth enough for a cubic spline), or for the first two smooth stand-ins of
    width w: the Gaussian blur t·Φ(t/w) + w·φ(t/w) of t₊, and ½t²·Φ + ½t·w·φ for ½t₊² (a C^∞
    stand-in, not its blur); both tend to the exact hinge on either side (t₊³/6 is twice
    differentiable as it is)."""
    tp = lib.fmax(t, 0) if lib is ca else np.maximum(t, 0)
    h3 = tp * tp * tp / 6
    if exact:
        return tp, 0.5 * tp * tp, h3
    z = t / w
    erf = ca.erf if lib is ca else _erf
    Phi = 0.5 * (1 + erf(z / _SQRT2))
    phi = _INV_SQRT2PI * lib.exp(-0.5 * z * z)
    h1 = t * Phi + w * phi
    h2 = 0.5 * t * t * Phi + 0.5 * t * w * phi
    return h1, h2, h3


def _erf(x: np.ndarray) -> np.ndarray:
    """erf elementwise (CasADi's, so that the numeric and symbolic paths are the same)."""
    x = np.asarray(x, dtype=float)
    return np.asarray(ca.erf(ca.DM(x.ravel()))).reshape(x.shape)


__all__ = ["Departure", "EnvelopePath", "OffsetPath"]
