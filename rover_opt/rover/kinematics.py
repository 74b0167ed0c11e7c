"""Closed-chain kinematics of a rover description on a terrain (docs/model.md §2–§4).

Coordinates ``c = [x_1 … x_nw, angles …]`` (see
:class:`~rover_opt.rover.description.RoverDescription`).
The reference wheel's contact abscissa ``s = x_ref`` is the independent coordinate; the
others, ``p``, follow from the closure equations Φ(c) = 0. Virtual normal offsets ζ_j of the
wheel centres from their paths (zero in the real motion) are kept as symbols so that the
ground forces can be found by Kane's virtual-speed method (paper §IV.6).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.compiled import compile_function, kernels_on, upgraded
from rover_opt.core.errors import AssemblyError, ConfigError
from rover_opt.core.expr import evaluate
from rover_opt.core.util import raise_if_interrupted
from rover_opt.ground.path import OffsetPath
from rover_opt.ground.terrain import Terrain, check_route
from rover_opt.rover.description import RoverDescription

# Common-subexpression elimination roughly halves the instructions of the SX functions.
CSE = {"cse": True}
#: Residual at which Newton's method on the closure stops, m.
NEWTON_TOL = 1e-12
#: Newton steps in the compiled march step (the 1 mm route needs 1–2; more go to Python).
KERNEL_NEWTON = 4


def rot(angle: Any) -> Any:
    """Λ(θ): rotates a body-frame vector into the world frame."""
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


@dataclass
class Symbols:
    """The symbolic model: every expression is in ``c``, ``zeta`` and ``theta``."""

    c: ca.SX
    zeta: ca.SX
    theta: ca.SX
    env: dict[str, Any]
    points: dict[str, ca.SX]        # world positions
    phi: ca.SX                       # closure residual, 2 rows per closure
    phi_names: list[str]             # closure name per row
    contact: list[tuple[ca.SX, ca.SX, ca.SX]]  # (ground point, ê_t, n̂) per wheel
    rho: list[ca.SX]                 # O'(x_j)·ê_t = |O'(x_j)|: centre speed per unit ẋ_j
    r: ca.SX


class Kinematics:
    """Symbolic closure equations plus numeric assembly for one rover on one terrain.

    Parameters
    ----------
    rover : RoverDescription
    terrain : Terrain
    """

    def __init__(self, rover: RoverDescription, terrain: Terrain, exact: bool = False):
        self.rover, self.terrain = rover, terrain
        self.radius0 = float(rover.parameters[rover.wheel_radius])
        # The route on flat-ground abscissas is no longer than along the path: one too long is
        # refused before the path is built (which took half a minute for 150 m).
        route = self._default_route(self.radius0, 0.05)
        check_route(terrain, route, self.radius0, terrain.source)
        #: The wheel-centre path (rover_opt.ground.path): the offset path on bumps a wheel follows,
        #: else the envelope of the wheel circle (smoothed, or with exact kinks).
        self.path = terrain.wheel_path(self.radius0, self.path_range(), exact, route)
        #: True on the analytic offset path (contact abscissas; r may be a design variable).
        self.on_offset_path = isinstance(self.path, OffsetPath)
        # Common-subexpression elimination pays on analytic paths; with spline call nodes it
        # costs more to build (1.6 s for CEDRA) than it saves in a run.
        self.cse = CSE if self.on_offset_path else {}
        nw, na = rover.n_wheels, len(rover.angles)
        self.nw, self.na, self.nc = nw, na, nw + na
        self.ref = rover.ref_index
        self.unknown = [i for i in range(self.nc) if i != self.ref]
        self.sym = self._build()
        S = self.sym
        phi0 = self._at_rest(S.phi)
        p_idx = self.unknown
        jac = ca.jacobian(S.phi, S.c)
        jz = ca.jacobian(S.phi, S.zeta)
        x_s = S.c[self.ref]
        rho_s = S.rho[self.ref]
        g_s = 1 / rho_s
        dg_s = ca.jacobian(g_s, x_s) * g_s  # d(g_s)/dσ with dσ = ρ ds
        self.closure = ca.Function(
            "closure", [S.c, S.theta],
            [phi0, self._at_rest(jac[:, p_idx]), self._at_rest(jac[:, self.ref]),
             self._at_rest(jz), g_s, dg_s],
            ["c", "theta"], ["phi", "phi_p", "phi_s", "phi_zeta", "g_s", "dg_s"], self.cse)
        G = ca.SX.sym("G", self.nc)
        self.closure_rate = ca.Function(
            "closure_rate", [S.c, G, S.theta],
            [self._at_rest(ca.jtimes(ca.mtimes(jac, G), S.c, G))],
            ["c", "G", "theta"], ["dphi_G"], self.cse)
        rho = ca.vertcat(*S.rho)
        drho = ca.vertcat(*[ca.jacobian(S.rho[j], S.c[j]) for j in range(nw)])
        self.rho_fun = ca.Function("rho", [S.c, S.theta], [rho, drho], ["c", "theta"],
                                   ["rho", "drho_dx"])
        names = list(S.points)
        self.point_names = names
        self.points_fun = ca.Function(
            "points", [S.c, S.theta], [self._at_rest(ca.horzcat(*[S.points[n] for n in names]))],
            ["c", "theta"], ["P"])
        self.contact_fun = ca.Function(
            "contact_frames", [S.c, S.theta],
            [ca.horzcat(*[g for g, _, _ in S.contact]), ca.horzcat(*[t for _, t, _ in S.contact]),
             ca.horzcat(*[n for _, _, n in S.contact])],
            ["c", "theta"], ["ground", "e_t", "n"])

    def _at_rest(self, e: Any) -> Any:
        return ca.substitute(e, self.sym.zeta, ca.DM.zeros(self.nw))

    def _build(self) -> Symbols:
        R = self.rover
        theta = ca.SX.sym("theta", len(R.parameters))
        c = ca.SX.sym("c", self.nc)
        zeta = ca.SX.sym("zeta", self.nw)
        env: dict[str, Any] = {n: theta[i] for i, n in enumerate(R.parameters)}
        for i, a in enumerate(R.angles):
            env[a] = c[self.nw + i]
        r = env[R.wheel_radius]
        contact, rho, paths = [], [], []
        for j in range(self.nw):
            xj = c[j]
            O, g, et, n = self.path.at(xj, r)
            contact.append((g, et, n))
            rho.append(ca.dot(ca.jacobian(O, xj), et))
            paths.append((O, n))
        root = R.wheels[R.root_index]
        pts: dict[str, ca.SX] = {root.centre: paths[R.root_index][0] + zeta[R.root_index]
                                 * paths[R.root_index][1]}

        def point(name: str) -> ca.SX:
            if name in pts:
                return pts[name]
            d = R.points[name]
            if d.mid:
                v = 0.5 * (point(d.mid[0]) + point(d.mid[1]))
            else:
                off = ca.vertcat(evaluate(d.offset[0], env), evaluate(d.offset[1], env))
                base = point(d.base)
                v = base + (ca.mtimes(rot(env[d.angle]), off) if d.angle else off)
            pts[name] = v
            return v

        for n in R.points:
            point(n)
        rows, names = [], []
        for j, w in enumerate(R.wheels):
            if j == R.root_index:
                continue
            O, n = paths[j]
            rows.append(pts[w.centre] - O - zeta[j] * n)
            names += [f"wheel {w.name} on ground"] * 2
        for name, (a, b) in R.loops.items():
            rows.append(pts[a] - pts[b])
            names += [name] * 2
        return Symbols(c, zeta, theta, env, pts, ca.vertcat(*rows), names, contact, rho, r)

    # ---- numeric assembly ------------------------------------------------------------------
    def path_g_s(self, xs: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """ds/dσ = 1/ρ of the reference wheel centre's path at abscissas ``xs`` (it depends on
        the abscissa and the wheel radius only, so no assembly is needed)."""
        xs = np.asarray(xs, float)
        g = self.closure.map(len(xs))(c=np.array([self.guess(x) for x in xs]).T,
                                      theta=theta)["g_s"]
        return np.asarray(g).ravel()

    def guess(self, x_ref: float) -> np.ndarray:
        """Rest-pose guess of ``c`` at a reference abscissa (from the description)."""
        R = self.rover
        x0 = R.wheels[self.ref].x_guess
        xs = [x_ref + w.x_guess - x0 for w in R.wheels]
        return np.array(xs + list(R.angles.values()), dtype=float)

    def assemble(self, x_ref: float, theta: np.ndarray, guess: np.ndarray | None = None,
                 tol: float = NEWTON_TOL, max_iter: int = 40) -> np.ndarray:
        """Solve Φ(c) = 0 for the coordinates at contact abscissa ``x_ref`` by Newton's method.

        Parameters
        ----------
        x_ref : float
            Reference wheel contact abscissa, m.
        theta : ndarray
            Parameter values in the description's order.
        guess : ndarray, optional
            Warm start for ``c`` (its reference entry is overwritten).

        Returns
        -------
        ndarray
            ``c`` on the branch the guess lies on.

        Raises
        ------
        AssemblyError
            Naming the closure with the largest residual and ``x_ref``.
        """
        c = (self.guess(x_ref) if guess is None else np.array(guess, dtype=float)).copy()
        c[self.ref] = x_ref
        idx = self.unknown
        res = best = np.inf
        stalled = 0
        for _ in range(max_iter):
            out = self.closure(c=c, theta=theta)
            phi = np.asarray(out["phi"]).ravel()
            res = np.abs(phi).max()
            if not np.isfinite(res):
                break
            if res < tol:
                return self._springs_apart(c, theta)
            # Six iterations without a tenth off the best residual: no solution near here
            # (past a dead point); a slow but sure convergence keeps shrinking it.
            best, stalled = (res, 0) if res < 0.9 * best else (best, stalled + 1)
            if stalled >= 6:
                break
            J = np.asarray(out["phi_p"])
            try:
                dp = np.linalg.solve(J, -phi)
            except np.linalg.LinAlgError:
                break
            # Damp steps that would jump branches (angles move by more than ~0.3 rad).
            scale = min(1.0, 0.3 / max(np.abs(dp).max(), 1e-300))
            step = scale * dp
            if res < 1e-4 and not self.on_offset_path:
                # Close to a solution Newton's step shrinks the residual; where it does not, a
                # wheel may sit on a corner of its path (the one-sided Jacobian of one side
                # overshoots to the other): try halving the step; if no halving helps (a near-
                # singular linkage converges slowly but surely), take the full step.
                trial_step = step
                for _ in range(20):
                    trial = c.copy()
                    trial[idx] += trial_step
                    r_new = np.abs(np.asarray(self.closure(c=trial, theta=theta)["phi"])).max()
                    if r_new < res:
                        step = trial_step
                        break
                    trial_step = 0.5 * trial_step
            c[idx] += step
        if res < 1e-9:
            return self._springs_apart(c, theta)
        phi = np.asarray(self.closure(c=c, theta=theta)["phi"]).ravel()
        worst = self.sym.phi_names[int(np.nanargmax(np.abs(np.nan_to_num(phi, nan=np.inf))))]
        raise AssemblyError(worst, x_ref, f"residual {np.fmax.reduce(np.abs(phi)):.2e} m",
                            source=self.rover.source, ref_name=self.position_name)

    def _springs_apart(self, c: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``c``, once every spring's two ends are apart there: a spring whose ends are one
        point pulls in no direction (its force R/|R| is 0/0)."""
        if not self.rover.springs:
            return c
        P = self.positions(c, theta)
        for i, sp in enumerate(self.rover.springs):
            d = float(np.linalg.norm(P[sp.b] - P[sp.a]))
            if not d > 1e-9:
                raise ConfigError(self.rover.source, f"springs[{i}]", (
                    f"the ends {sp.a} and {sp.b} of spring {sp.name} are one point "
                    f"({d:.2g} m apart at {self.position_name} = {c[self.ref]:.4f} m): a "
                    "spring's force acts along the line between its ends; place them apart"))
        return c

    def rates(self, c: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """G = dc/dσ at an assembled state (σ: arc length of the reference wheel centre)."""
        out = self.closure(c=c, theta=theta)
        g_s = float(out["g_s"])
        G = np.zeros(self.nc)
        G[self.ref] = g_s
        G[self.unknown] = np.linalg.solve(np.asarray(out["phi_p"]),
                                          -np.asarray(out["phi_s"]).ravel() * g_s)
        return G

    def march(self, xs: np.ndarray, theta: np.ndarray, c0: np.ndarray | None = None,
              progress: Any = None) -> np.ndarray:
        """Assemble along a route with warm starts and a first-order predictor.

        Each step is one call of the compiled :meth:`advance_kernel` (predictor and Newton
        steps in C); a step it does not close the way :meth:`assemble` would is redone by
        :meth:`assemble` (with its step halving). Under ``use_kernels(False)``, every step is
        the Python Newton of :meth:`assemble`.

        Returns an array of shape (len(xs), nc).
        """
        out = np.empty((len(xs), self.nc))
        c = self.assemble(float(xs[0]), theta, c0)
        out[0] = c
        fast = self.advance_kernel() if kernels_on() and len(xs) > 1 else None
        th = ca.DM(np.asarray(theta, dtype=float))
        for i in range(1, len(xs)):
            raise_if_interrupted()
            a, b = float(xs[i - 1]), float(xs[i])
            if fast is not None:
                cn, res, bad = fast(c, a, b, th)
                res = float(res)
                cn = np.asarray(cn).ravel()
                # The kernel's answer is the Python Newton's (to rounding) when it closed the
                # linkage and every step near a solution shrank the residual.
                c = cn if res < NEWTON_TOL and not float(bad) else self._advance(c, a, b, theta)
            else:
                c = self._advance(c, a, b, theta)
            out[i] = c
            if progress is not None:
                progress(i)
        return out

    def advance_kernel(self) -> ca.Function:
        """``(c, a, b, theta) -> (c_b, residual, bad)``: the predictor of :meth:`_advance` and
        :data:`KERNEL_NEWTON` damped Newton steps of :meth:`assemble` from the state ``c`` at
        reference position ``a`` to ``b`` (steps stop once the residual is below
        :data:`NEWTON_TOL`), as compiled C (:func:`rover_opt.core.compiled.compile_function`).
        ``bad`` is 1 where a step near a solution (residual < 1e-4) did not shrink the
        residual on a path with corners, where :meth:`assemble` would have halved it."""
        if "_advance_kernel" not in self.__dict__:
            self._advance_kernel = compile_function(self._advance_sx(),
                                                    f"advance_{self.rover.name}",
                                                    background=True)
        else:
            self._advance_kernel = upgraded(self._advance_kernel)
        return self._advance_kernel

    def _advance_sx(self) -> ca.Function:
        nc, ref, idx = self.nc, self.ref, self.unknown
        c0 = ca.SX.sym("c", nc)
        a, b = ca.SX.sym("a"), ca.SX.sym("b")
        theta = ca.SX.sym("theta", len(self.rover.parameters))
        out = self.closure(c=c0, theta=theta)
        g_s = out["g_s"]
        G = ca.SX.zeros(nc)
        G[ref] = g_s
        Gp = ca.solve(out["phi_p"], -out["phi_s"] * g_s)  # symbolic QR: generatable
        for k, i in enumerate(idx):
            G[i] = Gp[k]
        c = c0 + G / G[ref] * (b - a)
        c[ref] = b
        bad = ca.SX(0)
        prev = None
        res = None
        for k in range(KERNEL_NEWTON + 1):
            out = self.closure(c=c, theta=theta)
            res = ca.mmax(ca.fabs(out["phi"]))
            if prev is not None and not self.on_offset_path:
                took, res_prev = prev
                bad = ca.fmax(bad, took * (res_prev < 1e-4) * (res >= res_prev))
            if k == KERNEL_NEWTON:
                break
            dp = ca.solve(out["phi_p"], -out["phi"])
            scale = ca.fmin(1.0, 0.3 / ca.fmax(ca.mmax(ca.fabs(dp)), 1e-300))
            done = res < NEWTON_TOL
            cn = ca.SX(c)
            for j, i in enumerate(idx):
                cn[i] = c[i] + scale * dp[j]
            c = ca.if_else(done, c, cn)
            prev = (1 - done, res)
        return ca.Function("advance", [c0, a, b, theta], [c, res, bad],
                           ["c", "a", "b", "theta"], ["c_b", "residual", "bad"], self.cse)

    def _advance(self, c: np.ndarray, a: float, b: float, theta: np.ndarray,
                 depth: int = 0) -> np.ndarray:
        """The state at ``b`` from the state ``c`` at ``a``; a step Newton cannot take (a wheel
        turning a sharp corner of its path, where the rates jump) is halved, up to 2^-12."""
        G = self.rates(c, theta)
        pred = c + G / G[self.ref] * (b - a)
        try:
            return self.assemble(b, theta, pred)
        except AssemblyError:
            if depth >= 12:
                raise
        mid = 0.5 * (a + b)
        c = self._advance(c, a, mid, theta, depth + 1)
        return self._advance(c, mid, b, theta, depth + 1)

    def positions(self, c: np.ndarray, theta: np.ndarray) -> dict[str, np.ndarray]:
        """World positions of every named point, m."""
        P = np.asarray(self.points_fun(c=c, theta=theta)["P"])
        return {n: P[:, i] for i, n in enumerate(self.point_names)}

    @property
    def position_name(self) -> str:
        """``x_<wheel>`` (contact abscissa) on an offset path, ``s_<wheel>`` (position along
        the envelope path) otherwise: the reference coordinate in messages."""
        kind = "x" if self.on_offset_path else "s"
        return f"{kind}_{self.rover.reference_wheel}"

    def _default_route(self, r: float, margin: float) -> tuple[float, float]:
        """Contact abscissas of the reference wheel: the whole rover on flat ground before
        the terrain features, to the whole rover on flat ground after them."""
        if self.terrain.route is not None:
            return self.terrain.route
        R = self.rover
        g = np.array([w.x_guess for w in R.wheels]) - R.wheels[R.ref_index].x_guess
        if not self.terrain.features and self.terrain.profile is None:
            return (-0.5, 0.5)
        lo, hi = self.terrain.span
        return (lo - g.max() - r - margin, hi - g.min() + r + margin)

    def path_range(self) -> tuple[float, float]:
        """Ground abscissas the wheel-centre path covers: the default route with room for
        every wheel and for a study's margins and changed wheelbases, m."""
        g = np.array([w.x_guess for w in self.rover.wheels])
        spread = float(g.max() - g.min())
        lo, hi = self._default_route(self.radius0, 0.05)
        room = spread + 4 * self.radius0 + max(1.0, spread)
        return (float(lo) - room, float(hi) + room)

    def route(self, theta: np.ndarray, margin: float = 0.05) -> tuple[float, float]:
        """Default route of the reference wheel (its path parameter): the whole rover on flat
        ground before the terrain features, to the whole rover on flat ground after them
        (or the terrain's ``route``, contact abscissas on flat ground)."""
        r = float(theta[self.rover.parameter_names.index(self.rover.wheel_radius)])
        lo, hi = self._default_route(r, margin)
        return (self.path.from_abscissa(lo), self.path.from_abscissa(hi))
