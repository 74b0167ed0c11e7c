"""The pre-processor of paper §III.1: the wheel-centre path as the exact envelope of the wheel
circle rolled over a polyline ground (docs/model.md §11).

The centre of a wheel of radius r that touches the ground from above, at abscissa X, is at the
height Y(X) = max over ground points p with |p_x − X| ≤ r of p_y + √(r² − (p_x − X)²). For a
polyline the candidates are the offset lines of its segments and the circles about its
vertices; the path is a chain of exact pieces:

- ``line``: the offset of one segment (contact on the segment, normal the segment's),
- ``arc``: a circle of radius r about a convex vertex (contact at the vertex),
- ``wall``: a vertical line beside a vertical segment of the ground (contact on the wall),

joined tangentially or at kinks, where the wheel touches the ground at two places (a bridge
over a concave corner or a narrow dip). Every kink turns the path to the left.

The pieces are found on a grid of X (r/100) and every change of the highest candidate is
bisected until it is between two candidates that meet there, so a piece shorter than the grid
between two others is found (not one that starts and ends within one grid cell between two
sightings of the same candidate, nor one above the crossing of two consecutive segments' offsets
inside one cell: both need ground detail far below r/100); then its point is exact: the
tangent point of a segment and its end vertex, the
meeting point of two candidates, or the foot of a wall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRID_PER_RADIUS = 100      # X-grid of the search: r/100
CHUNK = 4096               # X values evaluated at once (memory ~ CHUNK × window)
_BISECT = 64


@dataclass(frozen=True)
class Piece:
    """One exact piece of the centre path, from (x0, y0) to (x1, y1).

    ``kind``: 'line' (``ref`` = segment index), 'arc' (``ref`` = vertex index) or 'wall'
    (``ref`` = the contact abscissa's vertex; ``side`` = +1 when the wall is ahead of the
    centre, −1 behind it)."""

    kind: str
    ref: int
    x0: float
    y0: float
    x1: float
    y1: float
    side: int = 0


@dataclass(frozen=True)
class Kink:
    """A corner of the path: the wheel touches the ground at two places.

    ``sigma``: arc length from the path's start, m; ``point``: the centre there; ``t_in``,
    ``t_out``: unit tangents before and after; ``k_in``, ``k_out``: curvature vectors
    (d²O/dσ²) before and after, 1/m; ``j_in``, ``j_out``: d³O/dσ³ before and after, 1/m²;
    ``angle``: the left turn, rad; ``vertex``: the ground vertex where the offsets of its two
    segments cross (a concave corner under the wheel), −1 for other kinks (a bridge between
    two contacts further apart, a wall's foot)."""

    sigma: float
    point: tuple[float, float]
    t_in: tuple[float, float]
    t_out: tuple[float, float]
    k_in: tuple[float, float]
    k_out: tuple[float, float]
    angle: float
    j_in: tuple[float, float] = (0.0, 0.0)
    j_out: tuple[float, float] = (0.0, 0.0)
    vertex: int = -1


class Envelope:
    """The exact centre path of a wheel of radius ``r`` on the polyline (``xv``, ``yv``).

    Parameters
    ----------
    xv, yv : ndarray
        Ground vertices, m: x non-decreasing, at most two vertices at one x (a wall).
    r : float
        Wheel radius, m.

    Attributes
    ----------
    pieces : list of Piece
    kinks : list of Kink
    lengths : ndarray
        Arc length of each piece, m.
    """

    def __init__(self, xv: np.ndarray, yv: np.ndarray, r: float):
        self.r = float(r)
        self.xv, self.yv = _clean(np.asarray(xv, float), np.asarray(yv, float))
        xv, yv = self.xv, self.yv
        dx, dy = np.diff(xv), np.diff(yv)
        self.seg = np.flatnonzero(dx > 0)              # non-vertical segments
        L = np.hypot(dx, dy)
        with np.errstate(invalid="ignore", divide="ignore"):
            self.d = np.stack([dx / L, dy / L], axis=1)  # unit direction per segment
        self.nrm = np.stack([-self.d[:, 1], self.d[:, 0]], axis=1)
        self._search()
        self.lengths = np.array([self._length(p) for p in self.pieces])
        self.kinks = self._kinks()

    # ---- candidates ----------------------------------------------------------------------
    # Candidate k < nv: the circle about vertex k; k ≥ nv: the offset of segment k − nv.
    def _domain(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nv, r = len(self.xv), self.r
        lo, hi = np.empty(k.shape), np.empty(k.shape)
        v = k < nv
        lo[v], hi[v] = self.xv[k[v]] - r, self.xv[k[v]] + r
        s = k[~v] - nv
        off = r * self.nrm[s, 0]
        lo[~v], hi[~v] = self.xv[s] + off, self.xv[s + 1] + off
        return lo, hi

    def _value(self, X: np.ndarray, k: np.ndarray, extend: bool = False) -> np.ndarray:
        """Y of candidate k at X (−inf outside its domain or for a vertical segment; with
        ``extend``, offset lines continue beyond their segment)."""
        nv, r = len(self.xv), self.r
        out = np.full(np.broadcast(X, k).shape, -np.inf)
        X, k = np.broadcast_arrays(X, k)
        v = k < nv
        dxv = X[v] - self.xv[k[v]]
        inside = np.abs(dxv) <= r * (1 + 1e-12)  # x_v − r itself, to rounding
        val = self.yv[k[v]] + np.sqrt(np.maximum(r * r - dxv**2, 0.0))
        out[v] = np.where(inside, val, -np.inf)
        s = k[~v] - nv
        ok = (self.xv[s + 1] > self.xv[s])
        n = self.nrm[s]
        x0 = self.xv[s] + r * n[:, 0]
        x1 = self.xv[s + 1] + r * n[:, 0]
        slope = np.where(ok, (self.yv[s + 1] - self.yv[s])
                         / np.where(ok, self.xv[s + 1] - self.xv[s], 1.0), 0.0)
        Xs = X[~v]
        val = self.yv[s] + r * n[:, 1] + (Xs - x0) * slope
        tol = 1e-12 * max(r, 1.0)
        inside = (Xs >= x0 - tol) & (Xs <= x1 + tol) if not extend else True
        out[~v] = np.where(ok & inside, val, -np.inf)
        return out

    def _best(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Highest candidate at each X: (Y, k)."""
        nv, r, xv, yv = len(self.xv), self.r, self.xv, self.yv
        if not hasattr(self, "_seg"):
            ns = nv - 1
            n = self.nrm
            ok = np.diff(xv) > 0
            slope = np.where(ok, np.diff(yv) / np.where(ok, np.diff(xv), 1.0), 0.0)
            self._seg = (xv[:ns] + r * n[:, 0], xv[1:] + r * n[:, 0], yv[:ns] + r * n[:, 1],
                         slope, ok)
        sx0, sx1, sy0, sslope, sok = self._seg
        Y, K = np.empty(len(X)), np.empty(len(X), dtype=int)
        # Chunks sized so that a chunk's candidate block stays near 4 million entries (a fine
        # sine puts 40,000 vertices under one wheel).
        win = np.searchsorted(xv, X + r, "right") - np.searchsorted(xv, X - r, "left")
        chunk = max(1, min(CHUNK, int(4_000_000 // max(int(win.max()) + 2, 1))))
        for c0 in range(0, len(X), chunk):
            x = X[c0:c0 + chunk, None]
            a = np.searchsorted(xv, x[:, 0] - r, "left")
            b = np.searchsorted(xv, x[:, 0] + r, "right")
            lo = np.maximum(a - 1, 0)
            w = int((b - lo).max()) + 1
            idx = lo[:, None] + np.arange(w)[None, :]
            # Vertex circles (vertices lo..b-1).
            iv = np.minimum(idx, nv - 1)
            dxv = x - xv[iv]
            vv = yv[iv] + np.sqrt(np.maximum(r * r - dxv * dxv, 0.0))
            vv[(idx >= np.minimum(b, nv)[:, None]) | (np.abs(dxv) > r * (1 + 1e-12))] = -np.inf
            # Segment offsets (segments lo..b-1).
            js = np.minimum(idx, nv - 2)
            tol = 1e-12 * max(r, 1.0)
            vs = sy0[js] + (x - sx0[js]) * sslope[js]
            vs[(idx >= np.minimum(b, nv - 1)[:, None]) | ~sok[js] | (x < sx0[js] - tol)
               | (x > sx1[js] + tol)] = -np.inf
            jv, jsg = np.argmax(vv, axis=1), np.argmax(vs, axis=1)
            rows = np.arange(len(x))
            bv, bs = vv[rows, jv], vs[rows, jsg]
            take_v = bv >= bs
            Y[c0:c0 + chunk] = np.where(take_v, bv, bs)
            K[c0:c0 + chunk] = np.where(take_v, iv[rows, jv], js[rows, jsg] + nv)
        return Y, K

    # ---- search ----------------------------------------------------------------------------
    def _search(self) -> None:
        r, xv = self.r, self.xv
        X0, X1 = xv[0] + 0.0, xv[-1] + 0.0
        n = max(int(math.ceil((X1 - X0) / (r / GRID_PER_RADIUS))), 2) + 1
        X = np.linspace(X0, X1, n)
        Y, K = self._best(X)
        if not np.all(np.isfinite(Y)):
            raise ValueError("the ground polyline leaves a gap under the wheel")
        ch = np.flatnonzero(K[1:] != K[:-1])
        a, b = X[ch].copy(), X[ch + 1].copy()
        A, B = K[ch].copy(), K[ch + 1].copy()
        done: list[tuple[float, float, int, int]] = []
        for _ in range(_BISECT):
            if len(a) == 0:
                break
            mid = 0.5 * (a + b)
            _, Km = self._best(mid)
            tiny = (b - a) <= 1e-13 * np.maximum(1.0, np.abs(a))
            adj = self._adjacent(A, B)
            fin = tiny | adj
            for i in np.flatnonzero(fin):
                done.append((a[i], b[i], A[i], B[i]))
            keep = ~fin
            a, b, A, B, mid, Km = a[keep], b[keep], A[keep], B[keep], mid[keep], Km[keep]
            isA, isB = Km == A, Km == B
            other = ~(isA | isB)
            na = np.concatenate([np.where(isA, mid, a), mid[other]])
            nb = np.concatenate([np.where(isB | other, mid, b), b[other]])
            nA = np.concatenate([A, Km[other]])
            nB = np.concatenate([np.where(other, Km, B), B[other]])
            a, b, A, B = na, nb, nA, nB
        for i in range(len(a)):
            done.append((a[i], b[i], A[i], B[i]))
        done.sort()
        J = np.array(done, dtype=float).reshape(-1, 4)
        self.pieces = self._chain(X0, X1, int(K[0]), J[:, 0], J[:, 1],
                                  J[:, 2].astype(int), J[:, 3].astype(int))

    def _adjacent(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """Segment s and its end vertex s+1, or vertex s and segment s (a tangent join)."""
        nv = len(self.xv)
        out = np.zeros(len(A), dtype=bool)
        sa, sb = A >= nv, B >= nv
        out |= sa & ~sb & (B == A - nv + 1)
        out |= ~sa & sb & (B - nv == A)
        # Consecutive segments meeting at a concave vertex (their offsets cross there).
        cc = sa & sb & (B == A + 1)
        if cc.any():
            i = A[cc] - nv
            d0, d1 = self.d[i], self.d[np.minimum(i + 1, len(self.d) - 1)]
            out[cc] = d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0] > 0
        return out

    def _joins(self, a: np.ndarray, b: np.ndarray, A: np.ndarray, B: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """The exact abscissa where candidate A gives way to B, and NaN for a continuous join
        or the height B starts at (a wall)."""
        nv, r = len(self.xv), self.r
        x = 0.5 * (a + b)
        ywall = np.full(len(a), np.nan)
        seg_end = (A >= nv) & (B == A - nv + 1)      # segment → its end vertex: tangent point
        if seg_end.any():
            x[seg_end] = self._domain(A[seg_end])[1]
        seg_start = (A < nv) & (B == A + nv)         # vertex → the segment it starts
        if seg_start.any():
            x[seg_start] = self._domain(B[seg_start])[0]
        # Consecutive segments at a concave vertex V: their offsets cross at
        # V + r·(n0 + n1)/(1 + n0·n1).
        conc = (A >= nv) & (B == A + 1)
        if conc.any():
            i = A[conc] - nv
            n0, n1 = self.nrm[i], self.nrm[i + 1]
            x[conc] = self.xv[i + 1] + r * (n0[:, 0] + n1[:, 0]) / (1 + np.sum(n0 * n1, axis=1))
        rest = ~(seg_end | seg_start | conc)

        def f(x: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
            return self._value(x, A, True) - self._value(x, B, True)

        fa, fb = f(a, A, B), f(b, A, B)
        with np.errstate(invalid="ignore"):
            crossing = np.isfinite(fa) & np.isfinite(fb) & (fa >= 0) & (fb <= 0)
            tiny = (b - a) <= 1e-12 * np.maximum(1.0, np.abs(a))
            close = np.abs(self._value(a, A) - self._value(b, B)) <= 1e-9 * max(r, 1.0)
        cont = rest & (crossing | (tiny & close))
        if cont.any():
            # A meeting point: bisection on the difference (offset lines extended).
            lo, hi, Ac, Bc = a[cont], b[cont], A[cont], B[cont]
            for _ in range(60):
                m = 0.5 * (lo + hi)
                with np.errstate(invalid="ignore"):
                    left = f(m, Ac, Bc) > 0
                lo, hi = np.where(left, m, lo), np.where(left, hi, m)
            x[cont] = 0.5 * (lo + hi)
        wall = rest & ~cont
        if wall.any():
            # A jump: the foot of a wall, where a vertex circle starts or ends.
            aw, bw, Aw, Bw = a[wall], b[wall], A[wall], B[wall]
            xw = 0.5 * (aw + bw)
            Bv = np.where(Bw < nv, Bw, 0)
            Av = np.where(Aw < nv, Aw, 0)
            start = (Bw < nv) & (aw <= self.xv[Bv] - r) & (self.xv[Bv] - r <= bw)
            end = ~start & (Aw < nv) & (aw <= self.xv[Av] + r) & (self.xv[Av] + r <= bw)
            xw = np.where(start, self.xv[Bv] - r, np.where(end, self.xv[Av] + r, xw))
            x[wall] = xw
            ywall[wall] = self._limit(xw, Bw)
        return x, ywall

    def _chain(self, X0: float, X1: float, k0: int, a: np.ndarray, b: np.ndarray,
               A: np.ndarray, B: np.ndarray) -> list[Piece]:
        nv = len(self.xv)
        xj, ywall = self._joins(a, b, A, B)
        xj = np.maximum.accumulate(np.concatenate([[X0], xj]))[1:]
        yA = self._limit(xj, A)
        starts_x = np.concatenate([[X0], xj])
        ks = np.concatenate([[k0], B])
        ys = np.concatenate([self._value(np.array([X0]), np.array([k0])),
                             np.where(np.isnan(ywall), yA, ywall)])
        ends_x = np.concatenate([xj, [X1]])
        ends_y = np.concatenate([yA, self._limit(np.array([X1]), np.array([ks[-1]]))])
        pieces: list[Piece] = []
        for i in range(len(ks)):
            k = int(ks[i])
            pieces.append(Piece("arc", k, starts_x[i], ys[i], ends_x[i], ends_y[i]) if k < nv
                          else Piece("line", k - nv, starts_x[i], ys[i], ends_x[i], ends_y[i]))
            if i < len(xj) and not np.isnan(ywall[i]):
                side = 1 if ywall[i] > yA[i] else -1
                ref = int(B[i] if B[i] < nv else A[i])
                pieces.append(Piece("wall", ref, xj[i], yA[i], xj[i], ywall[i], side))
        out = [p for p in pieces if self._length(p) > 1e-12]
        if not all(np.isfinite([p.x0, p.y0, p.x1, p.y1]).all() for p in out):
            raise RuntimeError("the envelope has a piece with a non-finite end (a bug)")
        return out

    def _limit(self, x: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Candidate k's value at x, clamped into its domain (its end value at a wall)."""
        lo, hi = self._domain(k)
        return self._value(np.minimum(np.maximum(x, lo), hi), k)

    # ---- geometry of pieces ----------------------------------------------------------------
    def _angles(self, p: Piece) -> tuple[float, float]:
        vx, vy = self.xv[p.ref], self.yv[p.ref]
        return math.atan2(p.y0 - vy, p.x0 - vx), math.atan2(p.y1 - vy, p.x1 - vx)

    def _length(self, p: Piece) -> float:
        if p.kind == "arc":
            a0, a1 = self._angles(p)
            return self.r * max(a0 - a1, 0.0)
        return math.hypot(p.x1 - p.x0, p.y1 - p.y0)

    def _tangents(self, p: Piece) -> tuple[np.ndarray, np.ndarray]:
        if p.kind == "line":
            t = self.d[p.ref]
            return t, t
        if p.kind == "wall":
            t = np.array([0.0, 1.0 if p.y1 > p.y0 else -1.0])
            return t, t
        a0, a1 = self._angles(p)
        return np.array([math.sin(a0), -math.cos(a0)]), np.array([math.sin(a1), -math.cos(a1)])

    def _curvature(self, p: Piece, end: int) -> np.ndarray:
        if p.kind != "arc":
            return np.zeros(2)
        a = self._angles(p)[end]
        return -np.array([math.cos(a), math.sin(a)]) / self.r

    def _jerk(self, p: Piece, end: int) -> np.ndarray:
        """d³O/dσ³ at an end of a piece: −ê_t/r² on an arc, 0 on a line or wall."""
        if p.kind != "arc":
            return np.zeros(2)
        return -self._tangents(p)[end] / self.r**2

    def _kinks(self) -> list[Kink]:
        out, s = [], 0.0
        for i in range(len(self.pieces) - 1):
            s += self.lengths[i]
            p, q = self.pieces[i], self.pieces[i + 1]
            t0, t1 = self._tangents(p)[1], self._tangents(q)[0]
            ang = math.atan2(t0[0] * t1[1] - t0[1] * t1[0], float(t0 @ t1))
            if abs(ang) > 1e-9:
                vertex = q.ref if p.kind == q.kind == "line" and q.ref == p.ref + 1 else -1
                out.append(Kink(s, (p.x1, p.y1), tuple(t0), tuple(t1),
                                tuple(self._curvature(p, 1)), tuple(self._curvature(q, 0)), ang,
                                tuple(self._jerk(p, 1)), tuple(self._jerk(q, 0)), vertex))
        return out

    def sampled_corner(self, k: Kink, corners: np.ndarray) -> bool:
        """Whether kink ``k`` is only the polyline's sampling of smooth ground: the wheel sits in
        one concave vertex that is not a corner of the ground (``corners``: the abscissas of
        its breaks, m), where the polyline turns no faster than a curve of radius r, i.e. its
        local radius (L₀ + L₁)/(2·angle) of the two segments is ≥ r. The smooth ground there
        is followable, so the path has no corner (docs/model.md §11.2)."""
        v = k.vertex
        if v <= 0 or v >= len(self.xv) - 1:
            return False
        if len(corners) and np.min(np.abs(corners - self.xv[v])) <= 1e-12 * max(1.0, abs(
                self.xv[v])):
            return False
        L = math.hypot(self.xv[v] - self.xv[v - 1], self.yv[v] - self.yv[v - 1]) \
            + math.hypot(self.xv[v + 1] - self.xv[v], self.yv[v + 1] - self.yv[v])
        return 0.5 * L / max(abs(k.angle), 1e-300) >= self.r

    # ---- samples ---------------------------------------------------------------------------
    def sample(self, h: float) -> dict[str, np.ndarray]:
        """The path at arc-length spacing ≤ ``h`` (every piece's ends included).

        Returns
        -------
        dict
            ``sigma`` (arc length from the start, m), ``O`` (centre, 2 × n), ``contact``
            (ground contact point, 2 × n), ``n`` (unit normal, contact → centre), ``piece``.
        """
        sig, s0 = [], 0.0
        for i, L in enumerate(self.lengths):
            t = np.linspace(0.0, 1.0, max(int(math.ceil(L / h)), 1) + 1)
            sig.append(s0 + L * (t if i == 0 else t[1:]))
            s0 += L
        sigma = np.concatenate(sig)
        return {"sigma": sigma, **self.at(sigma)}

    def at(self, sigma: np.ndarray) -> dict[str, np.ndarray]:
        """The path at arc lengths ``sigma`` (from the start, m; clipped to the path):
        ``O``, ``contact``, ``n`` (2 × len(sigma)) and ``piece`` (index)."""
        sigma = np.clip(np.asarray(sigma, dtype=float), 0.0, float(self.lengths.sum()))
        ends = np.cumsum(self.lengths)
        idx = np.minimum(np.searchsorted(ends, sigma, "left"), len(self.pieces) - 1)
        start = ends - self.lengths
        t = np.where(self.lengths[idx] > 0, (sigma - start[idx]) / self.lengths[idx], 0.0)
        t = np.clip(t, 0.0, 1.0)
        P = self.pieces
        kind = np.array([{"line": 0, "arc": 1, "wall": 2}[p.kind] for p in P])[idx]
        x0 = np.array([p.x0 for p in P])[idx]
        y0 = np.array([p.y0 for p in P])[idx]
        x1 = np.array([p.x1 for p in P])[idx]
        y1 = np.array([p.y1 for p in P])[idx]
        ref = np.array([p.ref for p in P])[idx]
        side = np.array([p.side for p in P], dtype=float)[idx]
        r = self.r
        O = np.stack([x0 + (x1 - x0) * t, y0 + (y1 - y0) * t])
        n = np.zeros_like(O)
        line, arc, wall = kind == 0, kind == 1, kind == 2
        n[:, line] = self.nrm[ref[line]].T
        n[0, wall] = -side[wall]
        if arc.any():
            vx, vy = self.xv[ref[arc]], self.yv[ref[arc]]
            a0 = np.arctan2(y0[arc] - vy, x0[arc] - vx)
            a1 = np.arctan2(y1[arc] - vy, x1[arc] - vx)
            a = a0 + (a1 - a0) * t[arc]
            n[:, arc] = np.stack([np.cos(a), np.sin(a)])
            O[:, arc] = np.stack([vx, vy]) + r * n[:, arc]
        return {"O": O, "contact": O - r * n, "n": n, "piece": idx}


def _clean(xv: np.ndarray, yv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop repeated points and interior vertices on a straight line (they would tie)."""
    keep = np.ones(len(xv), dtype=bool)
    keep[1:] = (np.diff(xv) != 0) | (np.diff(yv) != 0)
    xv, yv = xv[keep], yv[keep]
    if len(xv) < 3:
        return xv, yv
    d1x, d1y = xv[1:-1] - xv[:-2], yv[1:-1] - yv[:-2]
    d2x, d2y = xv[2:] - xv[1:-1], yv[2:] - yv[1:-1]
    cross = d1x * d2y - d1y * d2x
    scale = np.hypot(d1x, d1y) * np.hypot(d2x, d2y)
    straight = (np.abs(cross) <= 1e-13 * scale) & (d1x * d2x + d1y * d2y > 0)
    keep = np.ones(len(xv), dtype=bool)
    keep[1:-1] = ~straight
    return xv[keep], yv[keep]


__all__ = ["Envelope", "Kink", "Piece"]
