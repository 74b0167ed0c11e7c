"""Forces at the pin joints of a rover, from its dynamics (docs/model.md §5–§6).

At a state of the route, moving at speed u with acceleration u̇ under wheel torques τ and the
ground forces N_j, f_j that :class:`~rover_opt.rover.dynamics.RoverModel` gives for them, every
rigid frame of the rover obeys Newton–Euler:

    Σ F = Σ m·a_cm,      Σ M_O = Σ [I·α + (X_cm − O) × m·a_cm]

with gravity, the ground forces at the contact points, the springs, the motor torques (−τ_j on
wheel j, +τ_j on its carrier), the pin forces, and the inertia of the massive bodies and of the
wheels (which turn with their absolute rate φ̇_j = −ρ_j·ẋ_j/r). Massless frames balance with
zero inertia. The accelerations follow from ċ = G·u and c̈ = G·u̇ + H·u² (docs/model.md §4),
exactly, by CasADi's derivatives of the points. All frames' balances form one linear system in
the pin forces (3 rows per frame, 2 unknowns per pin), solved by least squares: it has more
rows than unknowns because N_j, f_j and u̇ are results of the same dynamics, and when they are
(as from :meth:`~rover_opt.rover.dynamics.Terms.ground_forces` with u̇ from eq. 54) the rows
agree and the residual, :attr:`JointForces.defect_force`, is rounding.

Which points are pins (read from the description alone)
-------------------------------------------------------
- *Frames*: every angle of ``angles`` is a rigid frame; every planar wheel is one more,
  ``"wheel <name>"``, turning about its centre.
- A point belongs to a frame when it is fixed in it: ``P: [base, angle, offset]`` belongs to
  ``angle``, and so does its ``base`` (the offset is drawn from there in that frame); a wheel's
  centre belongs to its carrier and to the wheel; a midpoint belongs to the frames both its
  points belong to. A point with a world offset (angle ``null``) belongs to no frame by itself.
- A loop ``[a, b]`` makes a and b one *place*. A place that belongs to two or more frames is a
  pin: all those frames turn about it.
- Loads act on one frame per point: a spring's end and a body's centre of mass on the frame
  the point is defined in (its ``angle``; the root wheel's centre: its carrier; a midpoint: the
  frame of its two points), a body's weight and inertia on the body's ``angle``.

Convention
----------
The root body is the root wheel's carrier. A frame's depth is the least number of pins between
it and the root body. At each pin the *parent* is the frame of least depth there (ties: the
first in ``angles``; wheels come after all angles), every other frame there is a *child*. The
force reported, ``F = (F_x, F_y)`` in N in the world frame, is the force exerted **by the
parent on the child** at the pin; the child exerts −F on the parent. So an axle's force is the
carrier's push on its wheel (on level ground at rest F_y = n_j·m_wheel·g − N_j < 0), and the
four-bar closure B of CEDRA, where the coupler β (depth 2) meets the lower rocker γ (depth 1),
reports the lower rocker's force on the coupler.

A pin is named after its place's point; a loop's place after the first of its points in the
order of ``points`` (the root wheel's centre first): CEDRA's ``four_bar: [B_rocker, B]`` is
``B``. A place with several children (three or more frames at one point) gives one pin per
child, named ``"<point>/<child frame>"``. Pins are listed in the order of ``points``, the axles
(places with a wheel) last in the order of ``wheels``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from rover_opt.core.util import per_model
from rover_opt.rover.description import RoverDescription
from rover_opt.rover.dynamics import GRAVITY, RouteTerms, RoverModel
from rover_opt.rover.traction import TractionController


class PinsUndefined(ValueError):
    """The description does not determine its pin forces: a frame no chain of pins connects to
    the root body, a spring ending on no frame, or a statically indeterminate set of pins."""


@dataclass(frozen=True)
class Pin:
    """One pin joint.

    Attributes
    ----------
    name : str
        The key of its force (see the module docstring).
    points : tuple of str
        The description's points at this place, the one it is named after first.
    parent, child : str
        Frames (an angle, or ``"wheel <name>"``): the force is the parent's on the child.
    """

    name: str
    points: tuple[str, ...]
    parent: str
    child: str


@dataclass(frozen=True)
class PinLayout:
    """The rigid frames and pins of a description.

    Attributes
    ----------
    frames : tuple of str
        The angles, then ``"wheel <name>"`` for every planar wheel.
    root : str
        The root body (the root wheel's carrier).
    depth : dict of str to int
        Pins between each frame and the root body.
    pins : tuple of Pin
    load_frame : dict of str to str or None
        The frame a load at each point acts on (None: a world-offset point, on no frame).
    """

    frames: tuple[str, ...]
    root: str
    depth: dict[str, int]
    pins: tuple[Pin, ...]
    load_frame: dict[str, str | None]


def wheel_frame(name: str) -> str:
    """The frame name of planar wheel ``name``."""
    return f"wheel {name}"


def pin_layout(rover: RoverDescription) -> PinLayout:
    """Find the pins of a description and which two frames each connects.

    Raises
    ------
    PinsUndefined
        A frame that no chain of pins connects to the root body (it would need a world offset
        or a joint the description does not have): its pin forces are undefined.
    """
    frames = tuple(rover.angles) + tuple(wheel_frame(w.name) for w in rover.wheels)
    order = {f: i for i, f in enumerate(frames)}
    root_wheel = rover.wheels[rover.root_index]
    names = [root_wheel.centre] + list(rover.points)
    member: dict[str, set[str]] = {n: set() for n in names}
    own: dict[str, str | None] = {n: None for n in names}
    own[root_wheel.centre] = root_wheel.carrier
    for n, d in rover.points.items():
        if d.mid is None and d.angle is not None:
            member[n].add(d.angle)
            member[d.base].add(d.angle)
            own[n] = d.angle
    for w in rover.wheels:
        member[w.centre] |= {w.carrier, wheel_frame(w.name)}
    # Midpoints of midpoints: repeat until nothing changes (the points form no cycle).
    changed = True
    while changed:
        changed = False
        for n, d in rover.points.items():
            if d.mid is None:
                continue
            a, b = d.mid
            common = member[a] & member[b]
            if not common <= member[n]:
                member[n] |= common
                changed = True
            if own[n] is None and own[a] is not None and own[a] == own[b]:
                own[n] = own[a]
                changed = True

    # Places: points a loop identifies are one place (union-find, the first name as root).
    place = {n: n for n in names}

    def find(n: str) -> str:
        while place[n] != n:
            n = place[n]
        return n

    rank = {n: i for i, n in enumerate(names)}
    for a, b in rover.loops.values():
        ra, rb = find(a), find(b)
        if ra != rb:
            lo, hi = sorted((ra, rb), key=rank.__getitem__)
            place[hi] = lo
    places: dict[str, list[str]] = {}
    for n in names:
        places.setdefault(find(n), []).append(n)
    place_frames = {p: set().union(*(member[n] for n in pts)) for p, pts in places.items()}

    depth = {rover.wheels[rover.root_index].carrier: 0}
    frontier = [next(iter(depth))]
    while frontier:
        nxt = []
        for f in frontier:
            for fs in place_frames.values():
                if f in fs:
                    for g in sorted(fs - depth.keys(), key=order.__getitem__):
                        depth[g] = depth[f] + 1
                        nxt.append(g)
        frontier = nxt
    loose = [f for f in frames if f not in depth]
    if loose:
        raise PinsUndefined(f"{rover.source}: frame {loose[0]!r} is not connected to the root body "
                         f"{rover.wheels[rover.root_index].carrier!r} by pins (no point is "
                         "shared with a connected frame), so its pin forces are undefined")

    wheel_of = {wheel_frame(w.name): j for j, w in enumerate(rover.wheels)}

    def sort_key(p: str) -> tuple[int, int]:
        axle = [wheel_of[f] for f in place_frames[p] if f in wheel_of]
        return (1, min(axle)) if axle else (0, rank[p])

    pins = []
    for p in sorted((p for p, fs in place_frames.items() if len(fs) >= 2), key=sort_key):
        fs = sorted(place_frames[p], key=lambda f: (depth[f], order[f]))
        parent, children = fs[0], fs[1:]
        for ch in sorted(children, key=order.__getitem__):
            name = p if len(children) == 1 else f"{p}/{ch}"
            pins.append(Pin(name, tuple(places[p]), parent, ch))
    return PinLayout(frames, rover.wheels[rover.root_index].carrier, depth, tuple(pins), own)


@dataclass(frozen=True)
class JointForces:
    """Pin forces at one state.

    Attributes
    ----------
    forces : dict of str to ndarray
        Pin name → (F_x, F_y), N, world frame: the parent frame's force on the child.
    pins : tuple of Pin
    defect_force, defect_moment : float
        Largest residual of the frames' force rows (N) and moment rows (N·m): rounding when
        u̇, N and f are those of the model for τ; larger when they are not.
    """

    forces: dict[str, np.ndarray]
    pins: tuple[Pin, ...]
    defect_force: float
    defect_moment: float

    def as_dict(self) -> dict[str, dict[str, float]]:
        """``{pin: {"x": F_x, "y": F_y}}`` in N, JSON-ready."""
        return {k: {"x": float(v[0]), "y": float(v[1])} for k, v in self.forces.items()}


class JointSolver:
    """The frames' Newton–Euler system of one model, built once as a CasADi function.

    Parameters
    ----------
    model : RoverModel

    Attributes
    ----------
    layout : PinLayout
    system : casadi.Function
        ``(c, G, H, theta, u, udot, tau, N, f) -> (A, b)``: the pin forces F (2 per pin, in
        the order of ``layout.pins``) solve A·F = b, 3 rows per frame (forces x, y in N, the
        moment about the frame's first pin in N·m).
    """

    def __init__(self, model: RoverModel):
        self.model = model
        R, kin = model.rover, model.kin
        S = kin.sym
        L = self.layout = pin_layout(R)
        nw, nf, npin = model.nw, len(L.frames), len(L.pins)
        fidx = {f: i for i, f in enumerate(L.frames)}
        c, theta = S.c, S.theta
        G, H = ca.SX.sym("G", model.nc), ca.SX.sym("H", model.nc)
        u, udot = ca.SX.sym("u"), ca.SX.sym("udot")
        tau, Nn, fr = ca.SX.sym("tau", nw), ca.SX.sym("N", nw), ca.SX.sym("f", nw)
        pos = {n: S.points[n] for n in S.points}

        def accel(X: Any) -> Any:
            """a = X_c·c̈ + (∂(X_c·G)/∂c·G)·u², with c̈ = G·u̇ + H·u²."""
            Xc = ca.jacobian(X, c)
            v = ca.mtimes(Xc, G)
            return v * udot + (ca.jtimes(v, c, G) + ca.mtimes(Xc, H)) * u**2

        # Each frame's moments are taken about its first pin (short lever arms: the moment
        # rows' rounding stays at the scale of the forces times the rover's size).
        origin: dict[str, Any] = {}
        for p in L.pins:
            for f in (p.parent, p.child):
                origin.setdefault(f, pos[p.points[0]])
        A = ca.SX.zeros(3 * nf, 2 * npin)
        b = ca.SX.zeros(3 * nf)

        def lever(f: str, X: Any) -> Any:
            return X - origin[f]

        for k, p in enumerate(L.pins):
            X = pos[p.points[0]]
            for f, sgn in ((p.child, 1.0), (p.parent, -1.0)):
                i, d = 3 * fidx[f], lever(f, X)
                A[i, 2 * k] += sgn
                A[i + 1, 2 * k + 1] += sgn
                A[i + 2, 2 * k] += -sgn * d[1]
                A[i + 2, 2 * k + 1] += sgn * d[0]

        def external(f: str, X: Any, F: Any) -> None:
            """An applied force F at X on frame f (moves to the right side)."""
            i, d = 3 * fidx[f], lever(f, X)
            b[i] -= F[0]
            b[i + 1] -= F[1]
            b[i + 2] -= d[0] * F[1] - d[1] * F[0]

        def inertia(f: str, m: Any, Icm: Any, X: Any, alpha: Any) -> None:
            i, d = 3 * fidx[f], lever(f, X)
            a = accel(X)
            b[i] += m * a[0]
            b[i + 1] += m * a[1]
            b[i + 2] += Icm * alpha + m * (d[0] * a[1] - d[1] * a[0])
            external(f, X, ca.vertcat(0, -m * GRAVITY))

        angle_of = {nw + i: a for i, a in enumerate(R.angles)}
        r = S.r
        for el in model.elements:
            if el.wheel is None:
                inertia(angle_of[el.angle], el.m, el.I, el.X, G[el.angle] * udot
                        + H[el.angle] * u**2)
            else:
                j = el.wheel
                # φ̇_j = −ρ_j·ẋ_j/r, so φ̈_j = −(ρ_j'·ẋ_j² + ρ_j·ẍ_j)/r.
                drho = ca.jacobian(S.rho[j], c[j])
                phidd = -(drho * (G[j] * u) ** 2 + S.rho[j] * (G[j] * udot + H[j] * u**2)) / r
                inertia(wheel_frame(R.wheels[j].name), el.m, el.I, el.X, phidd)
        for j, w in enumerate(R.wheels):
            g, et, n = S.contact[j]
            external(wheel_frame(w.name), g, fr[j] * et + Nn[j] * n)
            b[3 * fidx[wheel_frame(w.name)] + 2] -= -tau[j]
            b[3 * fidx[w.carrier] + 2] -= tau[j]
        for sp, desc in zip(model.springs, R.springs, strict=True):
            # Tension pulls the ends together: +T·R̂ on 'from', −T·R̂ on 'to' (R = to − from).
            pull = sp.tension * sp.R / sp.length
            for pt, F in ((desc.a, pull), (desc.b, -pull)):
                fr_pt = L.load_frame[pt]
                if fr_pt is None:
                    raise PinsUndefined(f"{R.source}: spring {desc.name!r} ends at {pt!r}, a world "
                                     "offset on no frame: the frame its force acts on is "
                                     "ambiguous")
                external(fr_pt, pos[pt], F)
        rest = [ca.substitute(e, S.zeta, ca.DM.zeros(nw)) for e in (A, b)]
        self.system = ca.Function("joint_system", [c, G, H, theta, u, udot, tau, Nn, fr], rest,
                                  ["c", "G", "H", "theta", "u", "udot", "tau", "N", "f"],
                                  ["A", "b"], kin.cse)

    def solve(self, c: np.ndarray, theta: np.ndarray, u: float, udot: float, tau: np.ndarray,
              N: np.ndarray, f: np.ndarray) -> JointForces:
        """Pin forces at one state; see :func:`joint_forces`."""
        rates = self.model.rates(c=c, theta=theta)
        out = self.system(c=c, G=rates["G"], H=rates["H"], theta=theta, u=u, udot=udot,
                          tau=tau, N=N, f=f)
        return self._forces(np.asarray(out["A"]), np.asarray(out["b"]).ravel())

    def solve_route(self, C: np.ndarray, theta: np.ndarray, u: np.ndarray, udot: np.ndarray,
                    tau: np.ndarray, N: np.ndarray, f: np.ndarray) -> list[JointForces]:
        """Pin forces at many states (first axis), the system built by one mapped call."""
        n = len(C)
        rates = self.model.rates.map(n)(c=C.T, theta=theta)
        out = self.system.map(n)(c=C.T, G=rates["G"], H=rates["H"], theta=theta, u=u,
                                 udot=udot, tau=tau.T, N=N.T, f=f.T)
        A, b = np.asarray(out["A"]), np.asarray(out["b"])
        k = A.shape[1] // n
        return [self._forces(A[:, i * k:(i + 1) * k], b[:, i]) for i in range(n)]

    def _forces(self, A: np.ndarray, b: np.ndarray) -> JointForces:
        """The least-squares pin forces of one state's system A·F = b."""
        x, _, rank, _ = np.linalg.lstsq(A, b, rcond=None)
        if rank < A.shape[1]:
            raise PinsUndefined(f"{self.model.rover.source}: the pin forces are statically "
                                f"indeterminate here (rank {rank} of {A.shape[1]} unknowns)")
        res = (A @ x - b).reshape(-1, 3)
        F = x.reshape(-1, 2)
        return JointForces({p.name: F[k] for k, p in enumerate(self.layout.pins)},
                           self.layout.pins, float(np.abs(res[:, :2]).max()),
                           float(np.abs(res[:, 2]).max()))


solver_for = per_model(JointSolver)


def joint_forces(model: RoverModel, c: np.ndarray, theta: np.ndarray | None, u: float,
                 udot: float, tau: np.ndarray, N: np.ndarray, f: np.ndarray) -> JointForces:
    """Force at every pin of the rover at one state, from all frames' Newton–Euler balances.

    Parameters
    ----------
    model : RoverModel
    c : ndarray (nc,)
        An assembled state (coordinates: m and rad).
    theta : ndarray or None
        Parameter values (None: the description's).
    u, udot : float
        Speed (m/s) and acceleration (m/s²) of the reference wheel's centre along its path.
    tau : ndarray (nw,)
        Wheel torques, N·m (on wheel j about −z, the reaction on its carrier).
    N, f : ndarray (nw,)
        Normal and friction forces, N, consistent with ``u``, ``udot`` and ``tau`` (e.g.
        :meth:`~rover_opt.rover.dynamics.Terms.ground_forces` with u̇ = ``Terms.udot``);
        otherwise the balances cannot all hold and :attr:`JointForces.defect_force` says by
        how much.

    Returns
    -------
    JointForces
        ``forces[pin]``: (F_x, F_y) in N, the parent frame's force on the child.
    """
    th = model.theta0 if theta is None else np.asarray(theta, dtype=float)
    arr = [np.asarray(a, dtype=float) for a in (c, tau, N, f)]
    return solver_for(model).solve(arr[0], th, float(u), float(udot), *arr[1:])


def route_joint_forces(model: RoverModel, C: np.ndarray, theta: np.ndarray,
                       terms: RouteTerms, u: np.ndarray, tau: np.ndarray
                       ) -> tuple[list[JointForces], np.ndarray, np.ndarray, np.ndarray]:
    """Pin forces at every state of a route with the model's own ground forces and u̇ for
    the torques (as :func:`joint_forces_at` per state, in one batch).

    Parameters
    ----------
    C : ndarray (n, nc)
        Assembled states.
    terms : RouteTerms
        Their terms (:meth:`~rover_opt.rover.dynamics.RoverModel.evaluate_route`).
    u, tau : ndarray (n,), (n, nw)
        Speeds (m/s) and wheel torques (N·m).

    Returns
    -------
    forces, udot, N, f
        The pin forces per state, and the u̇ (m/s²), normal and friction forces (N) of
        eq. 54 for those torques.
    """
    u, tau = np.asarray(u, dtype=float), np.asarray(tau, dtype=float)
    uc = u[:, None]
    N = terms.Nx0 + terms.Nx2 * uc**2 + np.einsum("nij,nj->ni", terms.Ntau, tau)
    f = terms.fx0 + terms.fx2 * uc**2 + np.einsum("nij,nj->ni", terms.ftau, tau)
    udot = np.array([terms.at(i).udot(u[i], tau[i]) for i in range(len(C))])
    th = np.asarray(theta, dtype=float)
    return solver_for(model).solve_route(np.asarray(C, float), th, u, udot, tau, N, f), udot, \
        N, f


def joint_forces_at(model: RoverModel, c: np.ndarray, u: float, udot: float = 0.0,
                    tau: np.ndarray | None = None, theta: np.ndarray | None = None
                    ) -> JointForces:
    """Pin forces at a state with the model's own ground forces.

    Parameters
    ----------
    c : ndarray
        An assembled state.
    u : float
        Speed, m/s.
    udot : float
        Wanted acceleration, m/s²: it selects the traction QP's torques when ``tau`` is None.
    tau : ndarray, optional
        Wheel torques, N·m (default: the least-loss traction QP's at ``u``, ``udot``).

    Notes
    -----
    N, f and the u̇ used are those of eq. 54 for these torques
    (:meth:`~rover_opt.rover.dynamics.Terms.ground_forces`, :meth:`~Terms.udot`): ``udot``
    itself when the torques meet eq. 54 at it.
    """
    th = model.theta0 if theta is None else np.asarray(theta, dtype=float)
    t = model.evaluate(c, th)
    if tau is None:
        tau = TractionController(model).solve(t, u, udot).tau
    tau = np.asarray(tau, dtype=float)
    N, f = t.ground_forces(u, tau)
    return joint_forces(model, c, th, u, t.udot(u, tau), tau, N, f)
