"""One route node of the design NLP: its block of the decision vector, its equalities and
inequalities, and its exact first and second derivatives (docs/model.md §8).

Node block x_i, in this order (:class:`NodeLayout`): ``cp`` (nc−1 coordinates other than
the reference abscissa, which is fixed at the node), ``Gp``, ``Hp`` (rates dc/dσ and d²c/dσ²
of those coordinates), ``lam`` (nc−1 multipliers of the closure that carry the ground forces,
in units of the rover's weight; with the ``'rates'`` formulation instead ``Gnp``, (nc−1)·nw,
column-major: the rates of the virtual normal speeds), ``tau`` (nw wheel torques, N·m),
``F`` (pin forces over the weight, with stress rows), ``brake`` (braking power over the weight
at 1 m/s, with regeneration below 1), on soft soil ``slip``, ``th1`` (nw each) and ``th1m``
(2·nw, with a drawbar-pull margin; :mod:`.soil_rows`), ``d``
(the free design, scaled; a copy per node), ``a``, ``b`` (the CG line's end points, m; a copy
per node), on soil ``soil_bounds`` (the epigraphs of sinkage, slip and margin; a copy per
node), ``mu`` (the friction coefficient the friction rows use: fixed at the rover's μ, or
free when the friction needed is an objective; a copy per node), and with a free speed profile
``u2`` (b = u², m²/s²) and ``du2`` (db/ds, m/s²). G, H and λ are unknowns tied by
Φ_p·G = −Φ_s·g_s, Φ_p·H = −(Φ_s·g_s' + ∂(Φ_c·G)/∂c·G), Φ_pᵀ·λ = R_p/(m·g) rather than a
symbolic solve (docs/model.md §8.8).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from rover_opt.design.checks import GeometricChecks
from rover_opt.design.nlp.slope_rows import SideSlopeRows
from rover_opt.design.nlp.soil_rows import SoilGround, soil_rows
from rover_opt.design.nlp.stress_rows import independent_rows
from rover_opt.rover.dynamics import GRAVITY
from rover_opt.rover.joints import solver_for
from rover_opt.rover.power import battery_power, motor_power
from rover_opt.rover.stress import stress_solver

if TYPE_CHECKING:
    from rover_opt.design.limits import Limits
    from rover_opt.design.nlp.space import DesignSpace
    from rover_opt.rover.dynamics import RoverModel


#: Widths of the smooth |M| and |N| of the stress rows, N·m and N (docs/model.md §17.4).
SMOOTH_MOMENT = 1e-3
SMOOTH_AXIAL = 1e-2

#: How a node carries its ground forces (:func:`build_node`).
FORMULATIONS = ("multipliers", "rates")


@dataclass(frozen=True)
class NodeLayout:
    """Slices of one node's block of the decision vector."""

    slices: dict[str, slice]
    size: int

    @classmethod
    def build(cls, nc: int, nw: int, n_free: int, free_speed: bool = False,
              formulation: str = "multipliers", n_pin_forces: int = 0,
              braking: bool = False, soil: SoilGround | None = None,
              n_slope: int = 0) -> NodeLayout:
        ground = (("lam", nc - 1) if formulation == "multipliers"
                  else ("Gnp", (nc - 1) * nw))
        sizes = [("cp", nc - 1), ("Gp", nc - 1), ("Hp", nc - 1), ground,
                 ("tau", nw), ("F", n_pin_forces), ("brake", nw if braking else 0),
                 ("slip", nw if soil else 0), ("th1", nw if soil else 0),
                 ("th1m", 2 * nw if soil and soil.margin else 0), ("dN", n_slope),
                 ("d", n_free), ("a", 2), ("b", 2),
                 ("soil_bounds", soil.n_bounds if soil else 0), ("mu", 1)]
        if free_speed:
            sizes += [("u2", 1), ("du2", 1)]
        out, k = {}, 0
        for nm, sz in sizes:
            out[nm] = slice(k, k + sz)
            k += sz
        return cls(out, k)

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]

    @property
    def free_speed(self) -> bool:
        return "u2" in self.slices

    @property
    def ground(self) -> str:
        """The slot of the ground-force unknowns: ``lam`` or ``Gnp``."""
        return "lam" if "lam" in self.slices else "Gnp"


@dataclass(frozen=True)
class NodeModel:
    """``node``: a route node's equalities, inequalities and objective pieces (SX), with the
    name of every row; ``multipliers`` gives λ of a state (the ``'multipliers'``
    formulation's warm start)."""

    node: ca.Function
    eq_names: list[str]
    ineq_names: list[str]
    multipliers: ca.Function | None
    #: Pin-force unknowns per node (2 per pin, in units of the rover's weight) when the
    #: structure's stresses are imposed (docs/model.md §17.4), else 0.
    n_pin_forces: int = 0
    #: The rover's weight at the description's parameters, N: the unit of the multipliers,
    #: the pin forces, and the soil's and side slope's rows.
    weight: float = 1.0


def build_node(model: RoverModel, limits: Limits, speed: float | None, checks: GeometricChecks,
               accel: float | None = None, formulation: str = "multipliers",
               braking: bool = False, stress_sections: tuple[int, ...] | None = None,
               soil: SoilGround | None = None, slope: SideSlopeRows | None = None
               ) -> NodeModel:
    """The per-node function ``(cp, Gp, Hp, lam | Gnp, tau, mu, u2, du2, s, g_hat, theta) ->
    eq, ineq, power, cg, rho, tau_phys, u, battery, work, mech``: closure and rate equations,
    eq. 54 (and equal torques with ``limits.torques == 'equal'``), and the inequalities ≥ 0
    (contact with friction coefficient ``mu``, motors, then the enabled geometric checks at
    ``limits``, then with a free profile |u̇| ≤ ``accel``); the battery's power (W), the
    motors' mechanical power Σ τ_j·ω_j (W) and the rover's mechanical energy (J).

    The ground forces come from the virtual-normal rows Q_nj, which are linear in their rates:
    Q_nj = Q_nj|_{Gn=0} + R·Gn_j, with one row R for every wheel (the residual of d'Alembert's
    principle along the coordinates). With ``formulation='multipliers'`` (the default) the
    node carries λ (nc−1 unknowns, the closure's Lagrange multipliers in units of the rover's
    weight m·g) with Φ_pᵀ·λ = R_p/(m·g), so that R·Gn_j = −m·g·Φ_ζ,jᵀ·λ: nc−1 unknowns and rows
    instead of (nc−1)·nw. With ``'rates'`` it carries the rates Gn_p themselves, tied by
    Φ_p·Gn_p = −Φ_ζ (the original transcription, kept as the independent check and the
    benchmark's old path).

    With ``speed`` (m/s) the rover moves at that constant speed: eq. 54 at u̇ = 0, and the
    inputs ``u2``, ``du2`` and ``g_hat`` are unused. With ``speed=None`` the speed is free:
    u² = ``u2``, u̇ = ½·``du2``·g_s (``du2`` = d(u²)/ds, m/s²), u = √``u2``; the acceleration
    rows bound ½·|du2|·``g_hat`` with ``g_hat`` the largest g_s = ds/dσ on the node's two
    intervals, so that |u̇| stays within ``accel`` between nodes too (d(u²)/ds is linear there,
    but g_s is not: it reaches 1.27 in the bump's concave foot).

    On ``soil`` (docs/model.md §18.4) the friction rows give way to the soil's
    (:func:`~.soil_rows.soil_rows`): the motors give the soil's torque, ``power`` is the lost
    power with the soil's losses and ``tau_phys`` the soil's torque per physical wheel."""
    if formulation not in FORMULATIONS:
        raise ValueError(f"unknown formulation {formulation!r}; allowed: "
                         f"{', '.join(FORMULATIONS)}")
    kin, R = model.kin, model.rover
    nc, nw, ref = model.nc, model.nw, kin.ref
    unk = kin.unknown
    th = ca.SX.sym("theta", len(model.theta0))
    s = ca.SX.sym("s")
    cp, Gp, Hp = (ca.SX.sym(n, nc - 1) for n in ("cp", "Gp", "Hp"))
    multipliers = formulation == "multipliers"
    ground = ca.SX.sym("lam", nc - 1) if multipliers else ca.SX.sym("Gnp", nc - 1, nw)
    tau = ca.SX.sym("tau", nw)
    # Stress rows for the sections listed (all loaded ones by default); none: no pin forces.
    stressed = limits.safety_factor is not None and R.structure is not None \
        and stress_sections != ()
    if stressed:
        joints, stress = solver_for(model), stress_solver(model)
    Fp = ca.SX.sym("F", 2 * len(joints.layout.pins) if stressed else 0)
    brake = ca.SX.sym("brake", nw if braking else 0)
    slip, th1 = ca.SX.sym("slip", nw if soil else 0), ca.SX.sym("th1", nw if soil else 0)
    th1m = ca.SX.sym("th1m", 2 * nw if soil and soil.margin else 0)
    bounds = ca.SX.sym("soil_bounds", soil.n_bounds if soil else 0)
    dN = ca.SX.sym("dN", slope.n if slope else 0)
    mu = ca.SX.sym("mu")
    u2s, du2s, g_hat = ca.SX.sym("u2"), ca.SX.sym("du2"), ca.SX.sym("g_hat")

    def full(xp: Any, xr: Any) -> Any:
        parts = [None] * nc
        for k, i in enumerate(unk):
            parts[i] = xp[k]
        parts[ref] = xr
        return ca.vertcat(*parts)

    c = full(cp, s)
    cl = kin.closure(c=c, theta=th)
    Jp, Js, g_s, dg_s = cl["phi_p"], cl["phi_s"], cl["g_s"], cl["dg_s"]
    G = full(Gp, g_s)
    H = full(Hp, dg_s)
    jt = kin.closure_rate(c=c, G=G, theta=th)["dphi_G"]
    eq = [cl["phi"], ca.mtimes(Jp, Gp) + Js * g_s, ca.mtimes(Jp, Hp) + Js * dg_s + jt]
    free = speed is None
    if free:  # free profile: u² and u̇ from the node's b = u² and db/ds
        u, u_sq, udot = ca.sqrt(u2s), u2s, 0.5 * du2s * g_s
    else:
        u, u_sq, udot = speed, speed**2, 0.0
    if multipliers:
        Gn = ca.SX.sym("Gn", nc, nw)
    else:  # the reference abscissa is unchanged by a virtual normal speed: that row is zero
        Gn = ca.vertcat(*[ground[unk.index(i), :] if i != ref else ca.SX.zeros(1, nw)
                          for i in range(nc)])
        eq.append(ca.vec(ca.mtimes(Jp, ground) + cl["phi_zeta"]))
    kr = model.kane_rows(c=c, G=G, H=H, Gn=Gn, theta=th)
    Q = (kr["Mr"] * udot + kr["Nr"] * u_sq + GRAVITY * kr["Wr"] + kr["kKr"]
         - ca.mtimes(kr["Er"], tau))
    # The rover's weight at the description's parameters, N: the unit of the multipliers
    # and the pin forces, and (times 1 m/s) of the braking rows.
    weight = GRAVITY * float(model.cg(c=np.zeros(nc), theta=model.theta0)["mass"])
    if multipliers:
        R_p = ca.jacobian(Q[1], Gn[:, 0])[unk].T / weight
        eq.append(ca.mtimes(Jp.T, ground) - R_p)
        Q = ca.substitute(Q, ca.vec(Gn), ca.SX.zeros(nc * nw))  # Q|_{Gn=0}
    Nf, ff = Q[1:1 + nw], Q[1 + nw:]  # no tangential row has a Gn term
    if multipliers:
        Nf = Nf - weight * ca.mtimes(cl["phi_zeta"].T, ground)
    eq.append(-Q[0])  # eq. 54: τ·E = M·u̇ + N·u² + g·W + kK
    pin_names: list[str] = []
    if stressed:
        # The pins' forces F (over the weight W) from the frames' Newton–Euler balances
        # A·F = b (rover_opt.rover.joints, which the re-run solves by least squares): A has
        # more rows than F has entries, the surplus being eq. 54 and the ground rows, which
        # the node holds anyway; so a square set of independent rows, picked once at the rest
        # pose (:func:`~.stress_rows.independent_rows`), gives the same F at a solution with
        # sparse rows.
        keep = independent_rows(model, joints)
        Ab = joints.system(c=c, G=G, H=H, theta=th, u=u, udot=udot, tau=tau, N=Nf, f=ff)
        eq.append((ca.mtimes(Ab["A"][keep, :], weight * Fp) - Ab["b"][keep]) / weight)
        frames = joints.layout.frames
        pin_names = [f"pin balance {frames[k // 3]} ({('x', 'y', 'moment')[k % 3]})"
                     for k in keep]
    E = kr["Er"][0, :].T
    n = ca.DM(model.counts)
    wn = R.wheel_names
    equal_names = []
    if limits.torques == "equal" and soil is None:  # the same torque on every physical wheel
        eq.append(tau[1:] / n[1:] - tau[0] / n[0])
        equal_names = [f"equal torques {w}" for w in wn[1:]]
    ineq, names = [], []

    def add(expr: Any, name: str) -> None:
        ineq.append(expr)
        names.append(name)

    drive, tau_phys = tau, tau / n  # what the motors give: planar, per physical wheel
    if soil is None:
        for j in range(nw):
            add(Nf[j] - limits.N_min, f"normal force {wn[j]}")
            add(mu * Nf[j] - ff[j], f"friction {wn[j]} (forward)")
            add(mu * Nf[j] + ff[j], f"friction {wn[j]} (backward)")
    else:
        sr = soil_rows(model, soil, th, tau, Nf, ff, E, G, u, slip, th1, th1m, bounds,
                       weight, limits.N_min, limits.torques == "equal")
        eq += sr.eq
        equal_names = sr.eq_names
        for expr, name in zip(sr.ineq, sr.ineq_names, strict=True):
            add(expr, name)
        drive, tau_phys = sr.drive, sr.torque
    slope_eq_names: list[str] = []
    if slope is not None:  # the side slope with the suspension free (slope_rows)
        s_eq, slope_eq_names, s_in, s_in_names = slope.rows(c, th, Nf, dN, weight)
        eq += s_eq
        for expr, name in zip(s_in, s_in_names, strict=True):
            add(expr, name)
    if limits.motor:
        mo = R.motors
        for j in range(nw):
            w2 = E[j] ** 2 * u_sq if free else (E[j] * u) ** 2
            lim = n[j] * mo.stall_torque * (1 - ca.sqrt(w2 + 1e-12) / mo.no_load_speed)
            if limits.motor_share != 1.0:
                lim = limits.motor_share * lim
            add(lim - drive[j], f"motor {wn[j]} (+)")
            add(lim + drive[j], f"motor {wn[j]} (-)")
    on = checks.enabled(limits)
    if on:
        g = checks.function(c=c, theta=th, limit=np.nan_to_num(checks.limit_vector(limits)))["g"]
        for i in on:
            add(g[i], checks.rows[i].name)
    if free and accel is not None:  # a drivable profile
        add(accel - 0.5 * du2s * g_hat, "acceleration (+)")
        add(accel + 0.5 * du2s * g_hat, "acceleration (-)")
    if stressed:
        # σ ≤ σ_allow at every checked section, one row each: σ_allow − (|M|·c/I + |N|/A) ≥ 0
        # with |x| ≈ √(x² + δ²) (never below |x|: on the safe side by δ·c/I, about a kPa),
        # over the largest σ_allow (rows of order one). Four rows ±M ± N would be exact and
        # smooth, at four times the rows.
        sec = stress.function(c=c, G=G, H=H, theta=th, u=u, udot=udot, tau=tau, F=weight * Fp)
        A_, I_, c_, fy = (stress.properties(th)[k] for k in range(4))
        scale = float(np.max(np.asarray(stress.properties(model.theta0)[3]))) \
            / limits.safety_factor
        for k, r in enumerate(stress.sections):
            M, Nx = sec["moment"][k], sec["axial"][k]
            if not r.checked or (M.is_zero() and Nx.is_zero()) or (
                    stress_sections is not None and k not in stress_sections):
                continue
            sigma = (ca.sqrt(M**2 + SMOOTH_MOMENT**2) * c_[k] / I_[k]
                     + ca.sqrt(Nx**2 + SMOOTH_AXIAL**2) / A_[k])
            add((fy[k] / limits.safety_factor - sigma) / scale,
                f"stress {r.link} at {r.end} (member {r.member})")
    cg = model.cg(c=c, theta=th)["cg"]
    power = R.motors.loss_coefficient * ca.sum1(tau**2 / n) if soil is None else sr.loss
    # The battery's power; with regeneration below 1, braking b_j ≥ max(−P_j, 0) per wheel
    # (unknowns ≥ 0 with rows b_j + P_j ≥ 0) carries the lost share of braking power: exact
    # where the battery energy is minimized or bounded, and without a kink. Without
    # ``braking`` the output stands only for η = 1 (an NLP not asked for it ignores it).
    if braking:
        P_motor = motor_power(R, tau, E * u, n, smooth=True)
        # In units of the power to lift the rover at 1 m/s (rows of order one).
        for j in range(nw):
            add((brake[j] + P_motor[j]) / weight, f"braking power {wn[j]}")
    battery = battery_power(R, tau, E * u, n, braking=brake if braking else ca.SX.zeros(nw))
    # The motors' mechanical power Σ τ_j·ω_j = u·τ·E and the rover's mechanical energy
    # ½·M·u² + V_g + V_s: by eq. 54 (with N = ½·dM/dσ, W and K the potentials' derivatives)
    # the first is the second's rate, so the battery's energy takes the work as a difference
    # of ends (NodeTranscription), not as a quadrature of a power that nearly cancels.
    work = u * ca.dot(E, tau)
    M_path = kr["Mr"][0]
    if multipliers:
        M_path = ca.substitute(M_path, ca.vec(Gn), ca.SX.zeros(nc * nw))
    V = model.potential(c=c, theta=th)
    mech = 0.5 * M_path * u_sq + V["V_gravity"] + V["V_spring"]
    rho = 1 / g_s
    eqv = ca.vertcat(*eq)
    slot = "lam" if multipliers else "Gnp"
    node = ca.Function("node", [cp, Gp, Hp, ground, tau, Fp, brake, slip, th1, th1m, dN,
                                bounds, mu, u2s, du2s, s, g_hat, th],
                       [eqv, ca.vertcat(*ineq), power, cg, rho, tau_phys, ca.SX(u), battery,
                        work, mech],
                       ["cp", "Gp", "Hp", slot, "tau", "F", "brake", "slip", "th1", "th1m",
                        "dN", "soil_bounds", "mu", "u2", "du2", "s", "g_hat", "theta"],
                       ["eq", "ineq", "power", "cg", "rho", "tau_phys", "u", "battery", "work",
                        "mech"],
                       kin.cse)
    phi = kin.sym.phi_names
    if multipliers:
        ground_names = [f"virtual work ({nm})" for i, nm in enumerate(R.coordinate_names)
                        if i != ref]
    else:
        ground_names = [f"rate Gn_{w} ({nm})" for w in wn for nm in phi]
    eq_names = ([f"closure {nm}" for nm in phi] + [f"rate G ({nm})" for nm in phi]
                + [f"rate H ({nm})" for nm in phi] + ground_names
                + ["equation of motion (eq. 54)"] + pin_names + equal_names + slope_eq_names)
    assert len(eq_names) == eqv.shape[0]
    # λ of a state (the warm start): the symbolic QR solve is evaluated once per node there.
    lam_of = (ca.Function("multipliers", [cp, Gp, Hp, tau, u2s, du2s, s, th],
                          [ca.solve(Jp.T, R_p)],
                          ["cp", "Gp", "Hp", "tau", "u2", "du2", "s", "theta"], ["lam"])
              if multipliers else None)
    return NodeModel(node, eq_names, names, lam_of, Fp.shape[0], weight)


#: What a node may add to the objective rows beyond the five every NLP carries: the battery's
#: energy (J) and the rover's mass (kg; the same at every node, so each carries 1/n of it).
EXTRAS = ("battery_energy", "mass")


class NodeTranscription:
    """A node's rows, objective pieces and their exact derivatives as functions of the node
    block ``x_i`` (with the node's abscissa ``s``, quadrature weight ``w`` and the bound
    ``g`` of ds/dσ around it that the acceleration rows use).

    Attributes
    ----------
    val : casadi.Function
        ``(x, s, w, g) -> gn, E, C, e, tau_phys, cg, q, h, T, X``: node rows (eq then ineq),
        energy and CG-straightness contributions, CG-line end rows ``e = [a − cg; b − cg]``,
        physical-wheel torques, CG, dc/ds, d²c/ds² of the coordinates (continuity), the
        node's share of the traversal time w·ρ/u (s), and its shares of the ``extras``
        (:data:`EXTRAS`; one entry each).
    jac : casadi.Function
        ``(x, s, w, g) -> ∂gn/∂x, ∂e/∂x, ∇E, ∇C, ∂q/∂x, ∂h/∂x, ∇T, ∂X/∂x`` (row vectors for E,
        C, T), and on soil ``P`` = ∂tau_phys/∂x.
    hess : casadi.Function
        ``(x, s, w, g, lam_g, lam_e, wE, wC, wq, wh, wT, wX) -> triu(∇²L)`` of the node's part of
        the Lagrangian with the given multipliers and weights (on soil also ``wP``, the
        multipliers of tau_phys in the peak-torque rows).
    ends : casadi.Function or None
        With ``battery_energy`` among the extras: ``(x, s) -> B, dB`` and ``ends_hess``
        ``(x, s, w) -> triu(w·∇²B)``, the rover's mechanical energy ½·M·u² + V_g + V_s at the
        node (J) with its gradient: the battery's energy takes the motors' work as
        B(last node) − B(first node), which its node shares leave out.

    Without ``extras`` X is empty: the NLP of a study that asks for none of them is the one
    it was before they existed.
    """

    def __init__(self, model: RoverModel, space: DesignSpace, nodes: NodeModel,
                 layout: NodeLayout, speed: float | None, n: int, extras: tuple[str, ...] = ()):
        nc = model.nc
        L = layout
        xi = ca.SX.sym("x", layout.size)
        s, w, gh = ca.SX.sym("s"), ca.SX.sym("w"), ca.SX.sym("g")
        theta = space.theta_of(xi[L["d"]])
        out = nodes.node(cp=xi[L["cp"]], Gp=xi[L["Gp"]], Hp=xi[L["Hp"]],
                         **{L.ground: ca.reshape(xi[L[L.ground]], nc - 1, -1)},
                         tau=xi[L["tau"]], F=xi[L["F"]], brake=xi[L["brake"]],
                         slip=xi[L["slip"]], th1=xi[L["th1"]], th1m=xi[L["th1m"]],
                         dN=xi[L["dN"]],
                         soil_bounds=xi[L["soil_bounds"]],
                         mu=xi[L["mu"]], s=s, g_hat=gh, theta=theta,
                         u2=xi[L["u2"]] if layout.free_speed else 0,
                         du2=xi[L["du2"]] if layout.free_speed else 0)
        gn = ca.vertcat(out["eq"], out["ineq"])
        self.n_eq, self.n_in = out["eq"].shape[0], out["ineq"].shape[0]
        self.ng = gn.shape[0]
        cg = out["cg"]
        u = out["u"] if speed is None else speed
        E = w * out["power"] * out["rho"] / u
        Tt = w * out["rho"] / u  # dt = ρ·ds/u
        # The battery's energy without the motors' work, which the transcription adds as the
        # mechanical energy's change between the route's ends (exactly the work: build_node).
        # As a quadrature of u·τ·E it was a sum of large terms of both signs that nearly
        # cancel, and it doubled Ipopt's iterations (docs/model.md §17.5).
        share = {"battery_energy": lambda: Tt * (out["battery"] - out["work"]),  # J
                 "mass": lambda: model.cg(c=ca.DM.zeros(nc), theta=theta)["mass"] / n}  # kg
        X = ca.vertcat(*[share[k]() for k in extras]) if extras else ca.SX(0, 1)
        Lv = xi[L["b"]] - xi[L["a"]]
        rel = cg - xi[L["a"]]
        dist = (rel[0] * Lv[1] - rel[1] * Lv[0]) / ca.norm_2(Lv)
        C = dist**2 / n
        e = ca.vertcat(xi[L["a"]] - cg, xi[L["b"]] - cg)
        # Derivatives along s of the node's coordinates (dc/ds = ρ·G, d²c/ds² = ρ²·H + ρ·ρ'·G)
        # for the continuity rows that tie consecutive nodes to one branch.
        c_full = ca.vertcat(xi[L["cp"]][: model.kin.ref], s, xi[L["cp"]][model.kin.ref:])
        cl = model.kin.closure(c=c_full, theta=theta)
        rho_s = 1 / cl["g_s"]
        q = rho_s * xi[L["Gp"]]
        h = rho_s**2 * xi[L["Hp"]] - rho_s**4 * cl["dg_s"] * xi[L["Gp"]]
        k = nc - 1
        lam_g = ca.SX.sym("lam_g", self.ng)
        lam_e = ca.SX.sym("lam_e", 4)
        wE, wC = ca.SX.sym("wE"), ca.SX.sym("wC")
        wq, wh = ca.SX.sym("wq", k), ca.SX.sym("wh", k)
        wT, wX = ca.SX.sym("wT"), ca.SX.sym("wX", len(extras))
        lag = (ca.dot(lam_g, gn) + ca.dot(lam_e, e) + wE * E + wC * C + ca.dot(wq, q)
               + ca.dot(wh, h) + wT * Tt + (ca.dot(wX, X) if extras else 0))
        # On soil the motors' torques are the soil's, nonlinear in the node's unknowns: the
        # peak-torque rows take their Jacobian ("P") and their multipliers ("wP") from here.
        # On rigid ground they are τ/n, whose constant Jacobian the transcription assembles.
        self.soil = L["th1"].stop > L["th1"].start
        tp = out["tau_phys"]
        wP = ca.SX.sym("wP", tp.shape[0] if self.soil else 0)
        if self.soil:
            lag = lag + ca.dot(wP, tp)
        soil_jac = ([ca.jacobian(tp, xi)], ["P"]) if self.soil else ([], [])
        self.val = ca.Function("node_val", [xi, s, w, gh],
                               [gn, E, C, e, out["tau_phys"], cg, q, h, Tt, X],
                               ["x", "s", "w", "g"],
                               ["gn", "E", "C", "e", "tau_phys", "cg", "q", "h", "T", "X"],
                               model.kin.cse)
        self.jac = ca.Function("node_jac", [xi, s, w, gh],
                               [ca.jacobian(gn, xi), ca.jacobian(e, xi), ca.gradient(E, xi).T,
                                ca.gradient(C, xi).T, ca.jacobian(q, xi), ca.jacobian(h, xi),
                                ca.gradient(Tt, xi).T, ca.jacobian(X, xi), *soil_jac[0]],
                               ["x", "s", "w", "g"],
                               ["gn", "e", "E", "C", "q", "h", "T", "X", *soil_jac[1]],
                               model.kin.cse)
        # The objective's pieces alone: Ipopt asks for ∇f at every iteration, and the full
        # node Jacobian (every row) would cost twice what AD of f does.
        self.grad = ca.Function("node_grad", [xi, s, w, gh],
                                [ca.gradient(E, xi), ca.gradient(C, xi), ca.gradient(Tt, xi),
                                 ca.jacobian(X, xi).T],
                                ["x", "s", "w", "g"], ["E", "C", "T", "X"], model.kin.cse)
        self.ends = self.ends_hess = None
        if "battery_energy" in extras:
            B, wB = out["mech"], ca.SX.sym("wB")
            self.ends = ca.Function("node_ends", [xi, s], [B, ca.gradient(B, xi)], ["x", "s"],
                                    ["B", "dB"], model.kin.cse)
            self.ends_hess = ca.Function("node_ends_hess", [xi, s, wB],
                                         [ca.triu(ca.hessian(wB * B, xi)[0])],
                                         ["x", "s", "w"], ["hess"], model.kin.cse)
        wp = ([wP], ["wP"]) if self.soil else ([], [])
        self.hess = ca.Function("node_hess", [xi, s, w, gh, lam_g, lam_e, wE, wC, wq, wh, wT,
                                              wX, *wp[0]],
                                [ca.triu(ca.hessian(lag, xi)[0])],
                                ["x", "s", "w", "g", "lam_g", "lam_e", "wE", "wC", "wq", "wh",
                                 "wT", "wX", *wp[1]],
                                ["hess"], model.kin.cse)
