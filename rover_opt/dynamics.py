"""Kane's equation of motion M·u̇ + N·u² + g·W + k·K = τ·E (paper eq. 54, DESIGN.md §4),
and the virtual-speed rows that give the ground forces (paper §IV.6).

One symbolic function, :attr:`RoverModel.kane_rows`, takes the state ``c``, the rates
``G = dc/dσ`` and ``H = dG/dσ``, the virtual-normal rates ``Gn`` and the parameters. Row 0 of
each output is eq. 54; rows 1…nw are the virtual normal speeds u_n,j and rows nw+1…2nw the
virtual tangential (slip) speeds u_t,j, for which Kane's equation reads

    Q_r = M_r·u̇ + N_r·u² + g·W_r + kK_r − E_r·τ,   Q_0 = 0, Q_nj = N_j, Q_tj = f_j.

G, H and Gn come from linear solves with the closure Jacobian Φ_p; :attr:`RoverModel.terms`
does them numerically inside the CasADi graph (DESIGN.md §4: a symbolic solve costs 50× more),
and the design NLP instead makes G, H, Gn unknowns tied by Φ_p·G = −Φ_s·g_s, etc.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from .expr import evaluate
from .kinematics import CSE, Kinematics
from .mechanism import RoverDescription
from .terrain import Terrain

GRAVITY = 9.81

TERM_NAMES = ["M", "N", "W", "kK", "E", "Nx0", "Nx2", "Ntau", "fx0", "fx2", "ftau", "G", "g_s"]


class RoverModel:
    """All model functions of one rover description on one terrain, built once.

    Parameters
    ----------
    rover : RoverDescription
    terrain : Terrain

    Attributes
    ----------
    kin : Kinematics
        Closure equations and assembly.
    kane_rows : casadi.Function
        ``(c, G, H, Gn, theta) -> (Mr, Nr, Wr, kKr, Er)``; see the module docstring.
    terms : casadi.Function
        ``(c, theta) -> M, N, W, kK, E, Nx0, Nx2, Ntau, fx0, fx2, ftau, G, g_s`` at an
        assembled state: eq. 54's coefficients and the ground-force maps
        N = Nx0 + Nx2·u² + Ntau·τ and f = fx0 + fx2·u² + ftau·τ (u̇ eliminated).
    """

    def __init__(self, rover: RoverDescription, terrain: Terrain):
        self.rover, self.terrain = rover, terrain
        self.kin = Kinematics(rover, terrain)
        self.theta0 = np.array(list(rover.parameters.values()), dtype=float)
        self.nw, self.nc = self.kin.nw, self.kin.nc
        self.counts = np.array(rover.counts, dtype=float)
        self._build_kane()
        self._build_terms()
        self._build_energy()

    # ---- parameters ------------------------------------------------------------------------
    def theta(self, **values: float) -> np.ndarray:
        """Parameter vector with some values replaced by name."""
        th = self.theta0.copy()
        names = self.rover.parameter_names
        for k, v in values.items():
            th[names.index(k)] = v
        return th

    def param(self, name: str, theta: np.ndarray | None = None) -> float:
        th = self.theta0 if theta is None else theta
        return float(th[self.rover.parameter_names.index(name)])

    # ---- massive elements ------------------------------------------------------------------
    def _elements(self) -> list[dict]:
        """Bodies and wheels with symbolic mass, inertia, CoM and rotation description."""
        R, S = self.rover, self.kin.sym
        na_idx = {a: self.nw + i for i, a in enumerate(R.angles)}
        els = []
        for b in R.bodies:
            els.append(dict(m=evaluate(b.mass, S.env), I=evaluate(b.inertia, S.env),
                            X=S.points[b.com], angle=na_idx[b.angle], wheel=None))
        mw, Iw = evaluate(R.wheel_mass, S.env), evaluate(R.wheel_inertia, S.env)
        for j, w in enumerate(R.wheels):
            els.append(dict(m=w.count * mw, I=w.count * Iw, X=S.points[w.centre], angle=None,
                            wheel=j))
        return els

    def _build_kane(self) -> None:
        S, nw, nc = self.kin.sym, self.nw, self.nc
        R = self.rover
        c, zeta, theta, r = S.c, S.zeta, S.theta, S.r
        G = ca.SX.sym("G", nc)
        H = ca.SX.sym("H", nc)
        Gn = ca.SX.sym("Gn", nc, nw)
        nr = 1 + 2 * nw
        zero_z = ca.DM.zeros(nw)
        na_idx = {a: nw + i for i, a in enumerate(R.angles)}

        def wheel_rate(j: int, g: Any) -> Any:
            """Absolute wheel rate −ρ_j·ẋ_j/r for coordinate rates g (rolling, DESIGN.md §2)."""
            return -S.rho[j] * g[j] / r

        def omega_rows(el: dict) -> tuple[list, Any]:
            """Partial angular velocities for all virtual speeds, and the angular acceleration
            coefficient of u² in the real motion."""
            if el["wheel"] is None:
                a = el["angle"]
                rows = [G[a]] + [Gn[a, j] for j in range(nw)] + [0] * nw
                return rows, H[a]
            j = el["wheel"]
            rows = [wheel_rate(j, G)] + [wheel_rate(j, Gn[:, i]) for i in range(nw)]
            rows += [1 / r if i == j else 0 for i in range(nw)]
            drho = ca.jacobian(S.rho[j], c[j])
            acc = -(drho * G[j] ** 2 + S.rho[j] * H[j]) / r
            return rows, acc

        Mr, Nr, Wr = [0] * nr, [0] * nr, [0] * nr
        for el in self._elements():
            X = el["X"]
            Xc = ca.jacobian(X, c)
            Xz = ca.jacobian(X, zeta)
            v = ca.mtimes(Xc, G)
            a = ca.jtimes(v, c, G) + ca.mtimes(Xc, H)
            V = [v] + [ca.mtimes(Xc, Gn[:, j]) + Xz[:, j] for j in range(nw)] + [0 * v] * nw
            W_rows, alpha = omega_rows(el)
            w_u = W_rows[0]
            for i in range(nr):
                Mr[i] += el["m"] * ca.dot(V[i], v) + el["I"] * W_rows[i] * w_u
                Nr[i] += el["m"] * ca.dot(V[i], a) + el["I"] * W_rows[i] * alpha
                Wr[i] += el["m"] * V[i][1]
        kKr = [0] * nr
        for sp in R.springs:
            Rv = S.points[sp.b] - S.points[sp.a]
            k = evaluate(sp.stiffness, S.env)
            l0 = evaluate(sp.free_length, S.env)
            Rc, Rz = ca.jacobian(Rv, c), ca.jacobian(Rv, zeta)
            dR = [ca.mtimes(Rc, G)] + [ca.mtimes(Rc, Gn[:, j]) + Rz[:, j] for j in range(nw)]
            dR += [0 * Rv] * nw
            fac = k * (1 - l0 / ca.norm_2(Rv))
            for i in range(nr):
                kKr[i] += fac * ca.dot(dR[i], Rv)
        Er = ca.SX.zeros(nr, nw)
        for j, w in enumerate(R.wheels):
            ca_i = na_idx[w.carrier]
            carrier = [G[ca_i]] + [Gn[ca_i, i] for i in range(nw)] + [0] * nw
            wheel = [wheel_rate(j, G)] + [wheel_rate(j, Gn[:, i]) for i in range(nw)]
            wheel += [1 / r if i == j else 0 for i in range(nw)]
            for i in range(nr):
                Er[i, j] = carrier[i] - wheel[i]

        def rest(e: Any) -> Any:
            return ca.substitute(ca.vertcat(*e) if isinstance(e, list) else e, zeta, zero_z)

        self.kane_rows = ca.Function(
            "kane_rows", [c, G, H, Gn, theta],
            [rest(Mr), rest(Nr), rest(Wr), rest(kKr), rest(Er)],
            ["c", "G", "H", "Gn", "theta"], ["Mr", "Nr", "Wr", "kKr", "Er"], CSE)

    def _build_terms(self) -> None:
        nc, kin = self.nc, self.kin
        c = ca.MX.sym("c", nc)
        theta = ca.MX.sym("theta", len(self.theta0))
        _, Jp, Js, Jz, g_s, dg_s = kin.closure(c, theta)
        # Insert the reference entry: G = P·G_p + e_ref·g_s with constant selection matrices.
        P = ca.DM.zeros(nc, nc - 1)
        for k, i in enumerate(kin.unknown):
            P[i, k] = 1
        e = ca.DM.zeros(nc)
        e[kin.ref] = 1
        Gp = ca.solve(Jp, -Js * g_s, "lapacklu", {})
        G = ca.mtimes(P, Gp) + e * g_s
        Gn = ca.mtimes(P, ca.solve(Jp, -Jz, "lapacklu", {}))
        jt = kin.closure_rate(c, G, theta)
        Hs = dg_s
        H = ca.mtimes(P, ca.solve(Jp, -(jt + Js * Hs), "lapacklu", {})) + e * Hs
        Mr, Nr, Wr, kKr, Er = self.kane_rows(c, G, H, Gn, theta)
        outs = self.eliminate(Mr, Nr, Wr, kKr, Er)
        self.terms = ca.Function("terms", [c, theta], list(outs) + [G, g_s], ["c", "theta"],
                                 TERM_NAMES)
        self.rates = ca.Function("rates", [c, theta], [G, H, Gn], ["c", "theta"],
                                 ["G", "H", "Gn"])

    def eliminate(self, Mr: Any, Nr: Any, Wr: Any, kKr: Any, Er: Any) -> tuple:
        """Eliminate u̇ with eq. 54 (paper eqs. 63–66).

        Returns M, N, W, kK, E (eq. 54) and Nx0, Nx2, Ntau, fx0, fx2, ftau with
        N_j = Nx0 + Nx2·u² + Ntau·τ and f_j = fx0 + fx2·u² + ftau·τ.
        """
        nw = self.nw
        M, N, W, kK, E = Mr[0], Nr[0], Wr[0], kKr[0], Er[0, :].T
        lam = Mr[1:] / M                  # ∂Q_r/∂u̇ per unit M
        x0 = GRAVITY * (Wr[1:] - lam * W) + (kKr[1:] - lam * kK)
        x2 = Nr[1:] - lam * N
        tau = ca.mtimes(lam, E.T) - Er[1:, :]
        return (M, N, W, kK, E, x0[:nw], x2[:nw], tau[:nw, :], x0[nw:], x2[nw:], tau[nw:, :])

    def _build_energy(self) -> None:
        S = self.kin.sym
        V_g = 0
        m_tot, cg = 0, 0
        for el in self._elements():
            V_g += el["m"] * GRAVITY * el["X"][1]
            m_tot += el["m"]
            cg += el["m"] * el["X"]
        V_s = 0
        for sp in self.rover.springs:
            Rv = S.points[sp.b] - S.points[sp.a]
            k = evaluate(sp.stiffness, S.env)
            l0 = evaluate(sp.free_length, S.env)
            V_s += 0.5 * k * (ca.norm_2(Rv) - l0) ** 2
        rest = self.kin._at_rest
        self.potential = ca.Function("potential", [S.c, S.theta], [rest(V_g), rest(V_s)],
                                     ["c", "theta"], ["V_gravity", "V_spring"])
        self.cg = ca.Function("cg", [S.c, S.theta], [rest(cg / m_tot), rest(m_tot)],
                              ["c", "theta"], ["cg", "mass"])

    # ---- numeric helpers -------------------------------------------------------------------
    def evaluate(self, c: np.ndarray, theta: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """All :attr:`terms` at one assembled state, as numpy arrays."""
        th = self.theta0 if theta is None else theta
        out = self.terms(c, th)
        return {k: np.asarray(v).squeeze() if np.asarray(v).size > 1 or k in ("Ntau", "ftau")
                else float(v) for k, v in zip(TERM_NAMES, out, strict=True)}

    def evaluate_route(self, C: np.ndarray, theta: np.ndarray | None = None
                       ) -> dict[str, np.ndarray]:
        """:attr:`terms` at many states at once through ``Function.map``.

        Returns arrays whose first axis is the state: M (n,), E (n, nw), Ntau (n, nw, nw)…
        """
        th = self.theta0 if theta is None else theta
        n = len(C)
        out = self.route_map(n)(C.T, th)  # map repeats an input given at its original size
        nw = self.nw
        res: dict[str, np.ndarray] = {}
        for k, v in zip(TERM_NAMES, out, strict=True):
            a = np.asarray(v)
            if k in ("Ntau", "ftau"):
                # Mapped matrices come side by side: (nw, n·nw) → (n, nw, nw).
                res[k] = a.reshape(nw, n, nw).transpose(1, 0, 2)
            elif a.shape[0] == 1:
                res[k] = a.ravel()
            else:
                res[k] = a.T
        return res

    def route_map(self, n: int) -> ca.Function:
        """``terms`` mapped over ``n`` states (cached)."""
        cache = self.__dict__.setdefault("_maps", {})
        if n not in cache:
            cache[n] = self.terms.map(n)
        return cache[n]

    def udot(self, t: dict, u: float, tau: np.ndarray) -> float:
        """Acceleration from eq. 54: u̇ = (τ·E − N·u² − g·W − kK)/M, m/s²."""
        return float((np.dot(tau, t["E"]) - t["N"] * u**2 - GRAVITY * t["W"] - t["kK"]) / t["M"])

    def ground_forces(self, t: dict, u: float, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normal and friction forces N_j, f_j (N) at speed ``u`` and torques ``tau``."""
        N = t["Nx0"] + t["Nx2"] * u**2 + t["Ntau"] @ tau
        f = t["fx0"] + t["fx2"] * u**2 + t["ftau"] @ tau
        return N, f

    def wheel_rates(self, t: dict, u: float) -> np.ndarray:
        """Wheel rates relative to their carriers ω_j = E_j·u, rad/s."""
        return np.asarray(t["E"]) * u

    def energy(self, c: np.ndarray, u: float, theta: np.ndarray | None = None) -> dict[str, float]:
        """Kinetic ½·M·u², gravity and spring potential energies, J."""
        th = self.theta0 if theta is None else theta
        t = self.evaluate(c, th)
        Vg, Vs = (float(v) for v in self.potential(c, th))
        return {"kinetic": 0.5 * t["M"] * u**2, "gravity": Vg, "spring": Vs}
