"""Kane's equation of motion M·u̇ + N·u² + g·W + k·K = τ·E (paper eq. 54, docs/model.md §5),
and the virtual-speed rows that give the ground forces (paper §IV.6, docs/model.md §6).

One symbolic function, :attr:`RoverModel.kane_rows`, takes the state ``c``, the rates
``G = dc/dσ`` and ``H = dG/dσ``, the virtual-normal rates ``Gn`` and the parameters. Row 0 of
each output is eq. 54; rows 1…nw are the virtual normal speeds u_n,j and rows nw+1…2nw the
virtual tangential (slip) speeds u_t,j, for which Kane's equation reads

    Q_r = M_r·u̇ + N_r·u² + g·W_r + kK_r − E_r·τ,   Q_0 = 0, Q_nj = N_j, Q_tj = f_j.

G, H and Gn come from linear solves with the closure Jacobian Φ_p; :attr:`RoverModel.terms`
does them inside the CasADi graph (symbolic QR, so that the function compiles to C), and
the design NLP instead makes G, H, Gn unknowns tied by Φ_p·G = −Φ_s·g_s, etc. (so that its
per-node functions stay small).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.compiled import compile_function, kernels_on, upgraded
from rover_opt.core.expr import evaluate
from rover_opt.ground.terrain import REFERENCE_TERRAIN, Terrain, check_route
from rover_opt.ground.terrain_file import load_terrain
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.kinematics import Kinematics
from rover_opt.rover.rover_file import load_rover
from rover_opt.rover.terms import _MATRICES, _SCALARS, GRAVITY, TERM_NAMES, RouteTerms, Terms


@dataclass(frozen=True)
class MassElement:
    """A massive element of the model, symbolic in the state ``c`` and parameters ``θ``.

    Attributes
    ----------
    name : str
        The body's name, or ``wheel <name>``.
    m, I : casadi.SX
        Mass (kg) and inertia about the centre of mass (kg·m²); a planar wheel carries
        ``count`` physical wheels.
    X : casadi.SX
        World position of the centre of mass (m), with the virtual normal offsets ζ.
    angle : int or None
        Index in ``c`` of the body's absolute angle (None for wheels).
    wheel : int or None
        Wheel index (None for bodies); a wheel rotates with its absolute rate φ̇_j.
    """

    name: str
    m: Any
    I: Any
    X: Any
    angle: int | None = None
    wheel: int | None = None


@dataclass(frozen=True)
class SpringElement:
    """A linear spring between two points, R = S_to − S_from (symbolic).

    The one definition of the spring's force law: tension F_i + k·(|R| − l0), potential
    F_i·(|R| − l0) + ½·k·(|R| − l0)², and its generalized force along any rate dR/dq of R
    (F_i: an extension spring's initial tension, 0 for the paper's spring).
    """

    name: str
    R: Any
    k: Any
    l0: Any
    F_i: Any = 0.0

    @property
    def length(self) -> Any:
        """|R|, m."""
        return ca.norm_2(self.R)

    @property
    def tension(self) -> Any:
        """F_i + k·(|R| − l0), N (positive when it pulls its ends together)."""
        return self.F_i + self.k * (self.length - self.l0)

    @property
    def potential(self) -> Any:
        """F_i·(|R| − l0) + ½·k·(|R| − l0)², J."""
        d = self.length - self.l0
        return self.F_i * d + 0.5 * self.k * d**2

    def generalized_force(self, dR: Any) -> Any:
        """∂V/∂q = tension·(R/|R|)·dR for the rates ``dR`` = ∂R/∂q (2×n): the spring's term
        k·K of eq. 54 when ``dR`` is the partial velocity of R."""
        return self.tension * ca.mtimes(self.R.T, dR) / self.length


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
    elements : tuple of MassElement
        Bodies, then wheels (in the description's order).
    springs : tuple of SpringElement
    kane_rows : casadi.Function
        ``(c, G, H, Gn, theta) -> (Mr, Nr, Wr, kKr, Er)``; see the module docstring.
    terms : casadi.Function
        ``(c, theta) -> M, N, W, kK, E, Nx0, Nx2, Ntau, fx0, fx2, ftau, G, g_s`` at an
        assembled state (see :class:`Terms`); SX, generatable as C (:meth:`kernel`).
    rates : casadi.Function
        ``(c, theta) -> G, H, Gn``; SX, generatable as C.
    terms_lu, rates_lu : casadi.Function
        The same with LAPACK LU solves in an MX graph (the original formulation).
    potential : casadi.Function
        ``(c, theta) -> V_gravity, V_spring`` (J).
    cg : casadi.Function
        ``(c, theta) -> cg, mass``: the whole rover's centre of mass (m) and mass (kg).
    """

    def __init__(self, rover: RoverDescription, terrain: Terrain, exact: bool = False):
        self.rover, self.terrain = rover, terrain
        self.exact = exact
        self.kin = Kinematics(rover, terrain, exact)
        self.theta0 = np.array(list(rover.parameters.values()), dtype=float)
        self.nw, self.nc = self.kin.nw, self.kin.nc
        self.counts = np.array(rover.counts, dtype=float)
        self.elements = self._elements()
        self.springs = self._springs()
        self._build_kane()
        self._build_terms()
        self._build_energy()

    @classmethod
    def from_files(cls, rover_path: str | Path, terrain_path: str | Path | None = None
                   ) -> RoverModel:
        """Load a rover and a terrain (default: the paper's reference bump, shipped with the
        package) and build the model, with its default route checked for length and
        followability (:func:`~rover_opt.ground.terrain.check_route`)."""
        tpath = Path(terrain_path) if terrain_path is not None else REFERENCE_TERRAIN
        rover = load_rover(rover_path)
        # A terrain in wheel radii is built for this rover's radius (docs/model.md §2).
        model = cls(rover, load_terrain(tpath, rover.parameters[rover.wheel_radius]))
        check_route(model.terrain, model.kin.route(model.theta0),
                    model.param(model.rover.wheel_radius), str(tpath))
        return model

    # ---- parameters ------------------------------------------------------------------------
    def theta(self, **values: float) -> np.ndarray:
        """Parameter vector with some values replaced by name."""
        th = self.theta0.copy()
        names = self.rover.parameter_names
        for k, v in values.items():
            th[names.index(k)] = v
        return th

    def param(self, name: str, theta: np.ndarray | None = None) -> float:
        """The value of one parameter in ``theta`` (default: the description's)."""
        th = self.theta0 if theta is None else theta
        return float(th[self.rover.parameter_names.index(name)])

    def spring_stiffness(self, theta: np.ndarray | None = None) -> np.ndarray:
        """Stiffness of every spring, N/m (its expression evaluated at ``theta``)."""
        th = self.theta0 if theta is None else theta
        return np.asarray(self._stiffness(th)).ravel()

    # ---- elements --------------------------------------------------------------------------
    def _elements(self) -> tuple[MassElement, ...]:
        R, S = self.rover, self.kin.sym
        angle = {a: self.nw + i for i, a in enumerate(R.angles)}
        els = [MassElement(b.name, evaluate(b.mass, S.env), evaluate(b.inertia, S.env),
                           S.points[b.com], angle=angle[b.angle]) for b in R.bodies]
        mw, Iw = evaluate(R.wheel_mass, S.env), evaluate(R.wheel_inertia, S.env)
        els += [MassElement(f"wheel {w.name}", w.count * mw, w.count * Iw, S.points[w.centre],
                            wheel=j) for j, w in enumerate(R.wheels)]
        return tuple(els)

    def _springs(self) -> tuple[SpringElement, ...]:
        S = self.kin.sym
        out = tuple(SpringElement(sp.name, S.points[sp.b] - S.points[sp.a],
                                  evaluate(sp.stiffness, S.env), evaluate(sp.free_length, S.env),
                                  evaluate(sp.initial_tension, S.env))
                    for sp in self.rover.springs)
        self._stiffness = ca.Function("stiffness", [S.theta],
                                      [ca.vertcat(*[s.k for s in out]) if out else ca.SX(0, 1)],
                                      ["theta"], ["k"])
        return out

    def _build_kane(self) -> None:
        S, nw, nc = self.kin.sym, self.nw, self.nc
        R = self.rover
        c, zeta, theta, r = S.c, S.zeta, S.theta, S.r
        G = ca.SX.sym("G", nc)
        H = ca.SX.sym("H", nc)
        Gn = ca.SX.sym("Gn", nc, nw)
        nr = 1 + 2 * nw
        angle = {a: nw + i for i, a in enumerate(R.angles)}

        def wheel_rate(j: int, g: Any) -> Any:
            """Absolute wheel rate −ρ_j·ẋ_j/r for coordinate rates g (rolling)."""
            return -S.rho[j] * g[j] / r

        def wheel_rows(j: int) -> list:
            """Partial absolute rates of wheel j for the real and the 2·nw virtual speeds."""
            return ([wheel_rate(j, G)] + [wheel_rate(j, Gn[:, i]) for i in range(nw)]
                    + [1 / r if i == j else 0 for i in range(nw)])

        def body_rows(a: int) -> list:
            return [G[a]] + [Gn[a, j] for j in range(nw)] + [0] * nw

        def omega_rows(el: MassElement) -> tuple[list, Any]:
            """Partial angular velocities for all speeds, and the angular acceleration
            coefficient of u² in the real motion."""
            if el.wheel is None:
                return body_rows(el.angle), H[el.angle]
            j = el.wheel
            drho = ca.jacobian(S.rho[j], c[j])
            return wheel_rows(j), -(drho * G[j] ** 2 + S.rho[j] * H[j]) / r

        def partial(X: Any) -> list:
            """Partial velocities of a point for the real and the virtual speeds."""
            Xc, Xz = ca.jacobian(X, c), ca.jacobian(X, zeta)
            return ([ca.mtimes(Xc, G)] + [ca.mtimes(Xc, Gn[:, j]) + Xz[:, j] for j in range(nw)]
                    + [ca.SX.zeros(X.shape[0])] * nw)

        Mr, Nr, Wr = [0] * nr, [0] * nr, [0] * nr
        for el in self.elements:
            V = partial(el.X)
            v = V[0]
            a = ca.jtimes(v, c, G) + ca.mtimes(ca.jacobian(el.X, c), H)
            W_rows, alpha = omega_rows(el)
            for i in range(nr):
                Mr[i] += el.m * ca.dot(V[i], v) + el.I * W_rows[i] * W_rows[0]
                Nr[i] += el.m * ca.dot(V[i], a) + el.I * W_rows[i] * alpha
                Wr[i] += el.m * V[i][1]
        kKr = [0] * nr
        for sp in self.springs:
            dR = partial(sp.R)
            for i in range(nr):
                kKr[i] += sp.generalized_force(dR[i])
        Er = ca.SX.zeros(nr, nw)
        for j, w in enumerate(R.wheels):
            carrier, wheel = body_rows(angle[w.carrier]), wheel_rows(j)
            for i in range(nr):
                Er[i, j] = carrier[i] - wheel[i]

        def rest(e: Any) -> Any:
            return self.kin._at_rest(ca.vertcat(*e) if isinstance(e, list) else e)

        self.kane_rows = ca.Function(
            "kane_rows", [c, G, H, Gn, theta],
            [rest(Mr), rest(Nr), rest(Wr), rest(kKr), rest(Er)],
            ["c", "G", "H", "Gn", "theta"], ["Mr", "Nr", "Wr", "kKr", "Er"], self.kin.cse)

    def _build_terms(self) -> None:
        self.terms, self.rates = self._terms_sx()
        self.terms_lu, self.rates_lu = self._terms_lu()

    def _selection(self) -> tuple[ca.DM, ca.DM]:
        """P (nc×(nc−1)) and e_ref with G = P·G_p + e_ref·g_s."""
        nc, kin = self.nc, self.kin
        P = ca.DM.zeros(nc, nc - 1)
        for k, i in enumerate(kin.unknown):
            P[i, k] = 1
        e = ca.DM.zeros(nc)
        e[kin.ref] = 1
        return P, e

    def _terms_sx(self) -> tuple[ca.Function, ca.Function]:
        """``terms`` and ``rates`` in SX: the solves with Φ_p are CasADi's symbolic QR, so the
        functions can be generated as C (:mod:`rover_opt.core.compiled`); they agree with the LAPACK
        LU formulation (:attr:`terms_lu`) to rounding (≈1e-14 relative on the reference)."""
        kin = self.kin
        c = ca.SX.sym("c", self.nc)
        theta = ca.SX.sym("theta", len(self.theta0))
        cl = kin.closure(c=c, theta=theta)
        Jp, Js, g_s, dg_s = cl["phi_p"], cl["phi_s"], cl["g_s"], cl["dg_s"]
        P, e = self._selection()
        G = ca.mtimes(P, ca.solve(Jp, -Js * g_s)) + e * g_s
        Gn = ca.mtimes(P, ca.solve(Jp, -cl["phi_zeta"]))
        jt = kin.closure_rate(c=c, G=G, theta=theta)["dphi_G"]
        H = ca.mtimes(P, ca.solve(Jp, -(jt + Js * dg_s))) + e * dg_s
        rows = self.kane_rows(c=c, G=G, H=H, Gn=Gn, theta=theta)
        outs = self.eliminate(rows["Mr"], rows["Nr"], rows["Wr"], rows["kKr"], rows["Er"])
        outs.update(G=G, g_s=g_s)
        terms = ca.Function("terms", [c, theta], [outs[k] for k in TERM_NAMES],
                            ["c", "theta"], list(TERM_NAMES), kin.cse)
        rates = ca.Function("rates", [c, theta], [G, H, Gn], ["c", "theta"],
                            ["G", "H", "Gn"], kin.cse)
        return terms, rates

    def _terms_lu(self) -> tuple[ca.Function, ca.Function]:
        """The original formulation: an MX graph with LAPACK LU solves (not generatable as
        C); the legacy path of :func:`rover_opt.core.compiled.use_kernels` and the reference the
        tests hold the SX functions to."""
        nc, kin = self.nc, self.kin
        c = ca.MX.sym("c", nc)
        theta = ca.MX.sym("theta", len(self.theta0))
        cl = kin.closure(c=c, theta=theta)
        Jp, Js, g_s, dg_s = cl["phi_p"], cl["phi_s"], cl["g_s"], cl["dg_s"]
        P, e = self._selection()
        G = ca.mtimes(P, ca.solve(Jp, -Js * g_s, "lapacklu", {})) + e * g_s
        Gn = ca.mtimes(P, ca.solve(Jp, -cl["phi_zeta"], "lapacklu", {}))
        jt = kin.closure_rate(c=c, G=G, theta=theta)["dphi_G"]
        H = ca.mtimes(P, ca.solve(Jp, -(jt + Js * dg_s), "lapacklu", {})) + e * dg_s
        rows = self.kane_rows(c=c, G=G, H=H, Gn=Gn, theta=theta)
        outs = self.eliminate(rows["Mr"], rows["Nr"], rows["Wr"], rows["kKr"], rows["Er"])
        outs.update(G=G, g_s=g_s)
        terms = ca.Function("terms", [c, theta], [outs[k] for k in TERM_NAMES],
                            ["c", "theta"], list(TERM_NAMES))
        rates = ca.Function("rates", [c, theta], [G, H, Gn], ["c", "theta"],
                            ["G", "H", "Gn"])
        return terms, rates

    def kernel(self, name: str) -> ca.Function:
        """The compiled form of :attr:`terms` or :attr:`rates` (``name``), compiled once per
        rover and terrain (:func:`rover_opt.core.compiled.compile_function`; CasADi's virtual
        machine where no compiler is); under ``use_kernels(False)`` the LAPACK LU original."""
        if not kernels_on():
            return {"terms": self.terms_lu, "rates": self.rates_lu}[name]
        cache = self.__dict__.setdefault("_kernels", {})
        if name not in cache:
            f = {"terms": self.terms, "rates": self.rates}[name]
            # Compiled where cached; else the VM now and a compile in the background (on new
            # ground the VM's whole run costs less than the compile: docs/model.md §15.8).
            cache[name] = compile_function(f, f"{name}_{self.rover.name}", background=True)
        else:
            cache[name] = upgraded(cache[name])
        return cache[name]

    def compile_kernels(self) -> bool:
        """Compile the :meth:`kernel` functions and the march's Newton step now, waiting for
        the compiler (not in the background): True when all three run compiled."""
        ks = self.__dict__.setdefault("_kernels", {})
        for name, f in (("terms", self.terms), ("rates", self.rates)):
            ks[name] = compile_function(f, f"{name}_{self.rover.name}")
        adv = self.kin._advance_kernel = compile_function(self.kin._advance_sx(),
                                                          f"advance_{self.rover.name}")
        return all(k.is_a("External") for k in (ks["terms"], ks["rates"], adv))

    def eliminate(self, Mr: Any, Nr: Any, Wr: Any, kKr: Any, Er: Any) -> dict[str, Any]:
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
        return dict(M=M, N=N, W=W, kK=kK, E=E, Nx0=x0[:nw], Nx2=x2[:nw], Ntau=tau[:nw, :],
                    fx0=x0[nw:], fx2=x2[nw:], ftau=tau[nw:, :])

    def _build_energy(self) -> None:
        S = self.kin.sym
        V_g = sum(el.m * GRAVITY * el.X[1] for el in self.elements)
        m_tot = sum(el.m for el in self.elements)
        cg = sum(el.m * el.X for el in self.elements) / m_tot
        V_s = sum((sp.potential for sp in self.springs), ca.SX(0))
        rest = self.kin._at_rest
        self.potential = ca.Function("potential", [S.c, S.theta], [rest(V_g), rest(V_s)],
                                     ["c", "theta"], ["V_gravity", "V_spring"])
        self.cg = ca.Function("cg", [S.c, S.theta], [rest(cg), rest(m_tot)],
                              ["c", "theta"], ["cg", "mass"])

    # ---- numeric helpers -------------------------------------------------------------------
    def evaluate(self, c: np.ndarray, theta: np.ndarray | None = None) -> Terms:
        """All :attr:`terms` at one assembled state."""
        th = self.theta0 if theta is None else theta
        out = self.kernel("terms")(c=c, theta=th)
        vals = {}
        for k in TERM_NAMES:
            a = np.asarray(out[k])
            vals[k] = a.item() if k in _SCALARS else (a if k in _MATRICES else a.ravel())
        return Terms(**vals)

    def evaluate_route(self, C: np.ndarray, theta: np.ndarray | None = None) -> RouteTerms:
        """:attr:`terms` at many states at once through ``Function.map``."""
        th = self.theta0 if theta is None else theta
        n = len(C)
        out = self.route_map(n)(c=C.T, theta=th)  # map repeats an input given at its own size
        nw = self.nw
        res: dict[str, np.ndarray] = {}
        for k in TERM_NAMES:
            a = np.asarray(out[k])
            if k in _MATRICES:
                # Mapped matrices come side by side: (nw, n·nw) → (n, nw, nw).
                res[k] = a.reshape(nw, n, nw).transpose(1, 0, 2)
            elif k in _SCALARS:
                res[k] = a.ravel()
            else:
                res[k] = a.T
        return RouteTerms(**res)

    def route_map(self, n: int) -> ca.Function:
        """``terms`` mapped over ``n`` states (cached): the compiled kernel
        (:meth:`kernel`), or the LAPACK LU original under ``use_kernels(False)``."""
        cache = self.__dict__.setdefault("_maps", {})
        f = self.kernel("terms")
        key = (n, kernels_on())
        if key not in cache or cache[key][0] is not f:  # a background compile came in
            cache[key] = (f, f.map(n))
        return cache[key][1]
