"""Internal forces and stresses of the structured links (:mod:`rover_opt.rover.structure`).

Every load on a link's frame comes from the pin forces of :mod:`rover_opt.rover.joints` and
the motion: the pin forces at its pins (the reported force is the parent frame's on the child,
so the parent feels −F), the springs ending on the frame, at a wheel's centre on its carrier
the axle's pin force and the motor's reaction torque +τ_j, and the weight and inertia
m·(g − a) and −I·α of every body on the frame: the link's own members as uniform rods
(exactly: the acceleration is affine along a rigid member), its joint masses at its vertices,
other bodies (the payload) at their centres of mass. A load at a point of the frame that is no
vertex of the link is carried to the nearest vertex (chosen once, at the description's
parameters) by a rigid arm.

The tree of members is rooted at the vertex nearest the frame's parent pin (the root body:
nearest the root wheel's centre). The section force at a member's end is the resultant of the
loads on its far side (away from the root): at the end nearer the root the far side includes
the member itself, at the other end it does not. Axial force N = R·ê (tension > 0, ê along
the member away from the root) and bending moment M (about +z, of the far side's loads about
the section); a link of ``count`` physical links side by side reports each one's share, 1/count.
Stress σ = |M|·c/I + |N|/A, allowable σ_allow = yield_strength / safety_factor (an argument,
a study's; 1 measures the margin to yield), margin (σ_allow − σ)/σ_allow. The frame's own
Newton–Euler balance, which the joint solve satisfies to rounding, makes the far side's and
the root side's sums agree; ``balance`` reports its residual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.errors import ArgumentError
from rover_opt.core.expr import evaluate
from rover_opt.core.util import per_model
from rover_opt.rover.description import Section, Structure, StructureLink
from rover_opt.rover.dynamics import GRAVITY, RouteTerms, RoverModel
from rover_opt.rover.joints import JointForces, joint_forces, pin_layout, route_joint_forces
from rover_opt.rover.structure import mass_per_length, section_area, tree, vertices
from rover_opt.rover.traction import TractionController


@dataclass(frozen=True)
class SectionRef:
    """A section at one end of one member.

    Attributes
    ----------
    link : str
    member : int
        Index in the link's members.
    end : str
        The point at that end.
    near : bool
        The end nearer the link's root (its far side includes the member).
    checked : bool
        The link's section has properties (False: ``mass_per_length`` only, no stress).
    """

    link: str
    member: int
    end: str
    near: bool
    checked: bool


@dataclass(frozen=True)
class SectionStress:
    """Internal forces and stress at one section (per physical link).

    Attributes
    ----------
    link, member, end : as in :class:`SectionRef`
    axial : float
        N, N (tension > 0).
    moment : float
        M, N·m.
    stress : float or None
        σ = |M|·c/I + |N|/A, Pa (None: the link has no section properties).
    margin : float or None
        (σ_allow − σ)/σ_allow (< 0: above the allowable stress).
    """

    link: str
    member: int
    end: str
    axial: float
    moment: float
    stress: float | None
    margin: float | None


@dataclass(frozen=True)
class StressResult:
    """The sections of every structured link at one state.

    Attributes
    ----------
    sections : tuple of SectionStress
        Per link, member and end (``a`` then ``b`` as the member is written).
    unchecked : tuple of str
        Links whose internal forces are given without a stress (mass-only sections).
    balance : dict of str to ndarray
        Per link, Σ of every load on its frame (F_x, F_y in N; moment about the root vertex in
        N·m, for the planar link): rounding when the pin forces are the model's.
    """

    sections: tuple[SectionStress, ...]
    unchecked: tuple[str, ...]
    balance: dict[str, np.ndarray]

    @property
    def worst(self) -> SectionStress | None:
        """The checked section of least margin (None: no section is checked)."""
        checked = [s for s in self.sections if s.margin is not None]
        return min(checked, key=lambda s: s.margin) if checked else None

    @property
    def least_margin(self) -> float | None:
        w = self.worst
        return None if w is None else w.margin


def section_properties(section: Section) -> tuple[Any, Any, Any] | None:
    """Area A (m²), second moment I (m⁴) and outer fibre distance c (m) of a tube section,
    as expressions of the parameters: a round tube of outer diameter D and wall t has
    I = π(D⁴ − (D−2t)⁴)/64, c = D/2, a square tube of side a has I = (a⁴ − (a−2t)⁴)/12,
    c = a/2 (A: :func:`~rover_opt.rover.structure.section_area`). None for a section given
    only by its mass per length."""
    if section.shape is None:
        return None
    D, t = (f"({e})" if isinstance(e, str) else float(e) for e in (section.outer, section.wall))
    quartic = f"{D}**4-({D}-2*{t})**4"
    k = math.pi / 64 if section.shape == "round_tube" else 1.0 / 12
    return section_area(section), f"{k!r}*({quartic})", f"0.5*{D}"


def yield_strength(structure: Structure, link: StructureLink) -> float | None:
    """The yield strength of a link's material, Pa (None: no stress check)."""
    if structure.sections[link.section].shape is None or link.material is None:
        return None
    return structure.materials[link.material].yield_strength


def _safety(safety_factor: float) -> float:
    sf = float(safety_factor)
    if not 1.0 <= sf <= 100.0:
        raise ArgumentError("safety_factor", f"must be in [1, 100] (on the yield strength), "
                            f"got {safety_factor!r}")
    return sf


def _cross(a: Any, b: Any) -> Any:
    return a[0] * b[1] - a[1] * b[0]


def _nearest(P: dict[str, np.ndarray], verts: list[str], points: tuple[str, ...]) -> str:
    """The vertex nearest any of ``points`` (the points of one place coincide)."""
    dist = {v: min(float(np.linalg.norm(P[p] - P[v])) for p in points) for v in verts}
    return min(verts, key=dist.__getitem__)


class StressSolver:
    """The section forces of every structured link as one CasADi function, built once.

    Parameters
    ----------
    model : RoverModel
        Of a description with a structure.
    roots : dict of str to str, optional
        A link's root vertex by link name, instead of the one nearest its frame's parent pin
        (the results agree to the frame's balance: a check).

    Attributes
    ----------
    sections : tuple of SectionRef
    function : casadi.Function
        ``(c, G, H, theta, u, udot, tau, F) -> (axial, moment, balance)``: N (N) and M (N·m)
        per section; F is the pin forces stacked in the order of ``pin_layout(...).pins``
        (x then y, N); balance 3 per link (see :class:`StressResult`).
    properties : casadi.Function
        ``theta -> (A, I, c, yield_strength)`` per section (m², m⁴, m, Pa; 0 where
        unchecked); σ_allow = yield_strength / safety_factor.
    """

    def __init__(self, model: RoverModel, roots: dict[str, str] | None = None):
        R = model.rover
        st = R.structure
        if st is None:
            raise ValueError(f"{R.source}: the description has no structure")
        self.model = model
        kin, S = model.kin, model.kin.sym
        L = self.layout = pin_layout(R)
        nw = model.nw
        c, theta = S.c, S.theta
        G, H = ca.SX.sym("G", model.nc), ca.SX.sym("H", model.nc)
        u, udot = ca.SX.sym("u"), ca.SX.sym("udot")
        tau = ca.SX.sym("tau", nw)
        F = ca.SX.sym("F", 2 * len(L.pins))
        pos = S.points
        g = ca.vertcat(0, -GRAVITY)
        # Where the loads are, once: the description's parameters, assembled at the route's
        # start (the points of one frame keep their distances in any pose).
        th0 = model.theta0
        P0 = kin.positions(kin.assemble(kin.route(th0)[0], th0), th0)
        angle_of = {nw + i: a for i, a in enumerate(R.angles)}
        com_of = {b.name: b.com for b in R.bodies}
        generated = set(st.bodies)

        def accel(X: Any) -> Any:
            Xc = ca.jacobian(X, c)
            v = ca.mtimes(Xc, G)
            return v * udot + (ca.jtimes(v, c, G) + ca.mtimes(Xc, H)) * u**2

        sections, axial, moment, balance = [], [], [], []
        for ln in st.links:
            f = ln.frame
            verts = vertices(ln)
            ai = nw + list(R.angles).index(f)
            alpha = G[ai] * udot + H[ai] * u**2

            def nearest(points: tuple[str, ...], verts: list[str] = verts) -> str:
                return _nearest(P0, verts, points)

            Fv = {v: ca.SX.zeros(2) for v in verts}
            Mv = {v: ca.SX(0) for v in verts}

            def load(points: tuple[str, ...], X: Any, force: Any, couple: Any = 0.0,
                     Fv: dict = Fv, Mv: dict = Mv, nearest: Any = nearest) -> None:
                v = nearest(points)
                Fv[v] += force
                Mv[v] += _cross(X - pos[v], force) + couple

            for k, p in enumerate(L.pins):
                Fk = F[2 * k: 2 * k + 2]
                for side, sgn in ((p.child, 1.0), (p.parent, -1.0)):
                    if side == f:
                        load(p.points, pos[p.points[0]], sgn * Fk)
            for sp, desc in zip(model.springs, R.springs, strict=True):
                pull = sp.tension * sp.R / sp.length
                for pt, Fs in ((desc.a, pull), (desc.b, -pull)):
                    if L.load_frame[pt] == f:
                        load((pt,), pos[pt], Fs)
            for j, w in enumerate(R.wheels):
                if w.carrier == f:
                    load((w.centre,), pos[w.centre], ca.SX.zeros(2), tau[j])
            for el in model.elements:
                if el.wheel is None and angle_of[el.angle] == f and el.name not in generated:
                    load((com_of[el.name],), el.X, el.m * (g - accel(el.X)), -el.I * alpha)
            for p, m in st.joints.items():
                if st.joint_link[p] == ln.name:
                    load((p,), pos[p], m * (g - accel(pos[p])))

            root = (roots or {}).get(ln.name)
            if root is not None and root not in verts:
                raise ArgumentError("roots", f"{root!r} is not a vertex of link {ln.name}; its "
                                    "vertices: " + ", ".join(verts))
            if root is None:
                parent = next((p.points for p in L.pins if p.child == f), None)
                root = nearest(parent or (R.wheels[R.root_index].centre,))
            # Breadth first from the root: each member's near end and far end.
            bfs = tree(ln.members, root)
            far_of = {i: (p, q) for i, p, q in bfs}
            order = [root] + [q for _, _, q in bfs]
            k_link = evaluate(mass_per_length(st, ln), S.env)
            acc = {v: accel(pos[v]) for v in verts}
            rod, sub = {}, {}
            for i, (p, q) in far_of.items():
                d = pos[q] - pos[p]
                m_e = k_link * ca.norm_2(d)
                rod[i] = (m_e * (g - 0.5 * (acc[p] + acc[q])),
                          m_e * _cross(d, 0.5 * (g - acc[p]) - (acc[q] - acc[p]) / 3))
            # Far side of every vertex (its subtree), leaves first: resultant and moment
            # about the vertex.
            for v in reversed(order):
                Rv, Mvv = Fv[v], Mv[v]
                for i, (p, q) in far_of.items():
                    if p == v:
                        Rq, Mq = sub[q]
                        Rv = Rv + Rq + rod[i][0]
                        Mvv = Mvv + Mq + _cross(pos[q] - pos[v], Rq) + rod[i][1]
                sub[v] = (Rv, Mvv)
            checked = st.sections[ln.section].shape is not None
            for i, m in enumerate(ln.members):
                p, q = far_of[i]
                e = (pos[q] - pos[p]) / ca.norm_2(pos[q] - pos[p])
                Rq, Mq = sub[q]
                for end in (m.a, m.b):
                    if end == q:
                        Rs, Ms = Rq, Mq
                    else:
                        Rs = Rq + rod[i][0]
                        Ms = Mq + _cross(pos[q] - pos[p], Rq) + rod[i][1]
                    sections.append(SectionRef(ln.name, i, end, end == p, checked))
                    axial.append(ca.dot(Rs, e) / ln.count)
                    moment.append(Ms / ln.count)
            balance += [sub[root][0][0], sub[root][0][1], sub[root][1]]

        self.sections = tuple(sections)
        outs = [ca.vertcat(*axial), ca.vertcat(*moment), ca.vertcat(*balance)]
        outs = [ca.substitute(o, S.zeta, ca.DM.zeros(nw)) for o in outs]
        self.function = ca.Function("link_sections", [c, G, H, theta, u, udot, tau, F], outs,
                                    ["c", "G", "H", "theta", "u", "udot", "tau", "F"],
                                    ["axial", "moment", "balance"], kin.cse)
        th = ca.SX.sym("theta", len(R.parameters))
        env = {n: th[i] for i, n in enumerate(R.parameters)}
        by_link = {ln.name: ln for ln in st.links}
        props = []
        for s in self.sections:
            ln = by_link[s.link]
            pr = section_properties(st.sections[ln.section])
            fy = yield_strength(st, ln)
            props.append([evaluate(e, env) for e in pr] + [fy] if pr and fy else [0.0] * 4)
        cols = [ca.vertcat(*[ca.SX(p[i]) for p in props]) for i in range(4)]
        self.properties = ca.Function("section_properties", [th], cols, ["theta"],
                                      ["A", "I", "c", "yield_strength"])

    def margin_rows(self, axial: Any, moment: Any, theta: Any, safety_factor: float = 1.0
                    ) -> Any:
        """σ_allow − (±M·c/I ± N/A) for every checked section and sign pair (4 rows per
        section, Pa), σ_allow = yield_strength / ``safety_factor``: all ≥ 0 is σ ≤ σ_allow.
        ``axial``, ``moment`` as :attr:`function` gives them (symbolic or numeric)."""
        sf = _safety(safety_factor)
        p = self.properties(theta)
        rows = []
        for i, s in enumerate(self.sections):
            if not s.checked:
                continue
            bend = moment[i] * p[2][i] / p[1][i]
            pull = axial[i] / p[0][i]
            rows += [p[3][i] / sf - (sb * bend + sa * pull) for sb in (1, -1) for sa in (1, -1)]
        return ca.vertcat(*rows)

    def evaluate(self, c: np.ndarray, theta: np.ndarray, u: float, udot: float,
                 tau: np.ndarray, forces: JointForces, safety_factor: float = 1.0
                 ) -> StressResult:
        """The sections at one state with its pin forces (see :func:`link_stresses`)."""
        return self.evaluate_route(np.asarray(c, float)[None, :], theta, np.array([u]),
                                   np.array([udot]), np.atleast_2d(tau), [forces],
                                   safety_factor)[0]

    def evaluate_route(self, C: np.ndarray, theta: np.ndarray, u: np.ndarray,
                       udot: np.ndarray, tau: np.ndarray, forces: list[JointForces],
                       safety_factor: float = 1.0) -> list[StressResult]:
        """The sections at many states (first axis) with their pin forces, by one mapped
        call of :attr:`function`."""
        sf = _safety(safety_factor)
        n = len(C)
        rates = self.model.rates.map(n)(c=C.T, theta=theta)
        Fv = np.array([np.concatenate([jf.forces[p.name] for p in self.layout.pins])
                       for jf in forces]).T
        out = self.function.map(n)(c=C.T, G=rates["G"], H=rates["H"], theta=theta, u=u,
                                   udot=udot, tau=np.asarray(tau).T, F=Fv)
        N, M, bal = (np.asarray(out[k]) for k in ("axial", "moment", "balance"))
        A, I, cc, fy = (np.asarray(v).ravel() for v in self.properties(theta))
        allow = fy / sf
        checked = np.array([s.checked for s in self.sections])
        with np.errstate(divide="ignore", invalid="ignore"):  # unchecked: no section
            sig = np.abs(M) * (cc / I)[:, None] + np.abs(N) / A[:, None]
            marg = (allow[:, None] - sig) / allow[:, None]
        st = self.model.rover.structure
        assert st is not None
        unchecked = tuple(dict.fromkeys(s.link for s in self.sections if not s.checked))
        out_: list[StressResult] = []
        for j in range(n):
            res = tuple(SectionStress(s.link, s.member, s.end, float(N[i, j]), float(M[i, j]),
                                      float(sig[i, j]) if checked[i] else None,
                                      float(marg[i, j]) if checked[i] else None)
                        for i, s in enumerate(self.sections))
            b = bal[:, j].reshape(-1, 3)
            out_.append(StressResult(res, unchecked,
                                     {ln.name: b[i] for i, ln in enumerate(st.links)}))
        return out_


stress_solver = per_model(StressSolver)


def link_stresses(model: RoverModel, c: np.ndarray, theta: np.ndarray | None, u: float,
                  udot: float, tau: np.ndarray, N: np.ndarray, f: np.ndarray,
                  safety_factor: float = 1.0) -> StressResult:
    """Axial force, bending moment, stress and margin at both ends of every member.

    Parameters
    ----------
    model : RoverModel
        Of a description with a structure.
    c, theta, u, udot, tau, N, f
        As :func:`~rover_opt.rover.joints.joint_forces` (an assembled state, parameters or
        None, speed m/s, acceleration m/s², wheel torques N·m, ground forces N), whose pin
        forces load the links.
    safety_factor : float
        σ_allow = yield_strength / safety_factor (in [1, 100]; 1: the margin to yield).
    """
    th = model.theta0 if theta is None else np.asarray(theta, dtype=float)
    c, tau = np.asarray(c, dtype=float), np.asarray(tau, dtype=float)
    forces = joint_forces(model, c, th, u, udot, tau, N, f)
    return stress_solver(model).evaluate(c, th, float(u), float(udot), tau, forces,
                                         safety_factor)


def route_stresses(model: RoverModel, C: np.ndarray, theta: np.ndarray, terms: RouteTerms,
                   u: np.ndarray, tau: np.ndarray, safety_factor: float = 1.0
                   ) -> list[StressResult]:
    """:func:`link_stresses` at every state of a route, with the model's own ground forces
    and u̇ for the torques ``tau`` (n, nw) at speeds ``u`` (n,), in one batch
    (:func:`~rover_opt.rover.joints.route_joint_forces`)."""
    forces, udot, _, _ = route_joint_forces(model, C, theta, terms, u, tau)
    return stress_solver(model).evaluate_route(np.asarray(C, float), np.asarray(theta, float),
                                               np.asarray(u, float), udot,
                                               np.asarray(tau, float), forces, safety_factor)


def link_stresses_at(model: RoverModel, c: np.ndarray, u: float, udot: float = 0.0,
                     tau: np.ndarray | None = None, theta: np.ndarray | None = None,
                     safety_factor: float = 1.0) -> StressResult:
    """:func:`link_stresses` with the model's own ground forces and u̇ for the torques
    (default: the least-loss traction QP's at ``u``, ``udot``), as
    :func:`~rover_opt.rover.joints.joint_forces_at`."""
    th = model.theta0 if theta is None else np.asarray(theta, dtype=float)
    t = model.evaluate(c, th)
    if tau is None:
        tau = TractionController(model).solve(t, u, udot).tau
    tau = np.asarray(tau, dtype=float)
    N, f = t.ground_forces(u, tau)
    return link_stresses(model, c, th, u, t.udot(u, tau), tau, N, f, safety_factor)


__all__ = ["SectionRef", "SectionStress", "StressResult", "StressSolver", "link_stresses",
           "link_stresses_at", "route_stresses", "section_properties", "stress_solver",
           "yield_strength"]
