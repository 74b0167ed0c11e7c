"""Internal forces and stresses of structured links (rover_opt.rover.stress): a cantilever by
hand, the pin forces at a link's ends, the far side against the root side, and the symbolic
rows the design NLP imposes."""

import math

import casadi as ca
import numpy as np
import pytest

from rover_opt import RoverModel, load_rover, load_terrain, rover_from_dict
from rover_opt.core.errors import ArgumentError
from rover_opt.ground.terrain import FLAT
from rover_opt.rover.dynamics import GRAVITY
from rover_opt.rover.joints import joint_forces, joint_forces_at
from rover_opt.rover.stress import StressSolver, link_stresses, link_stresses_at, stress_solver
from rover_opt.rover.traction import TractionController
from tests.common import BUMP, assemble_at
from tests.rover.test_structure import AL, BUILT, RHO, cart_with, round_area

D, T = 0.03, 0.002                      # m, the cart's tube
A_TUBE = round_area(D, T)
I_TUBE = math.pi * (D**4 - (D - 2 * T) ** 4) / 64
SAFETY = 1.5
ALLOW = 276.0e6 / SAFETY                # Pa, 6061-T6 at a safety factor of 1.5
M_BODY, M_JOINT, A_C, H_C, L = 12.0, 0.2, 0.25, 0.15, 0.6   # the cart (tests/common.py)


def cantilever(section: dict) -> RoverModel:
    """The cart with a frame of two members from its rear axle R: to the front axle F and up
    to the body's centre of mass C, which carries the body and a 0.2 kg joint."""
    return RoverModel(rover_from_dict(cart_with({
        "materials": AL, "sections": {"s": section},
        "links": {"frame": {"members": [["R", "F"], ["R", "C"]], "section": "s",
                            **({"material": "al"} if "shape" in section else {})}},
        "joints": {"C": M_JOINT}})), FLAT)


def by_hand(m_per_l: float) -> dict:
    """At rest: (N, M) at each end by statics. Member R→C is a cantilever loaded at its tip
    by the body and the joint (moment about R: −W·a, the rod's own weight at a/2); member
    R→F carries the front axle's load N_F − m_w·g at F (vertical: no axial force), whose
    moment about R balances the cantilever's."""
    RC = math.hypot(A_C, H_C)
    m_RC = m_per_l * RC
    tip = (M_BODY + M_JOINT) * GRAVITY
    M_root = tip * A_C + m_RC * GRAVITY * A_C / 2
    return {(0, "R"): (0.0, M_root), (0, "F"): (0.0, 0.0),
            (1, "R"): (-(tip + m_RC * GRAVITY) * H_C / RC, -M_root),
            (1, "C"): (-tip * H_C / RC, 0.0)}


def rest(model):
    c = model.kin.assemble(L, model.theta0)
    return link_stresses_at(model, c, 0.0, tau=np.zeros(2), safety_factor=SAFETY)


def test_cantilever_bending_stress_by_hand():
    model = cantilever({"shape": "round_tube", "outer": D, "wall": T})
    res = rest(model)
    hand = by_hand(RHO * A_TUBE)
    assert [(s.member, s.end) for s in res.sections] == list(hand)
    for s in res.sections:
        N, M = hand[(s.member, s.end)]
        assert s.axial == pytest.approx(N, abs=1e-9)
        assert s.moment == pytest.approx(M, abs=1e-9)
        sigma = abs(M) * (D / 2) / I_TUBE + abs(N) / A_TUBE
        assert s.stress == pytest.approx(sigma, rel=1e-9, abs=1e-3)
        assert s.margin == pytest.approx((ALLOW - sigma) / ALLOW, rel=1e-12)
    root = res.sections[2]
    # 12.2 kg on a 0.25 m arm and the tube's own 0.14 kg: 30.09 N·m, 26.0 MPa of bending and
    # 0.35 MPa of compression in a 30 × 2 mm tube.
    assert root.moment == pytest.approx(-30.09, abs=0.005)
    assert root.stress == pytest.approx(26.40e6, rel=1e-3)
    assert res.worst is root and res.least_margin == pytest.approx(0.8565, abs=1e-4)
    assert np.abs(res.balance["frame"]).max() < 1e-10


def test_a_mass_only_link_has_forces_but_no_stress():
    model = cantilever({"mass_per_length": 0.4})
    res = rest(model)
    hand = by_hand(0.4)
    for s in res.sections:
        assert (s.axial, s.moment) == pytest.approx(hand[(s.member, s.end)], abs=1e-9)
        assert s.stress is None and s.margin is None
    assert res.unchecked == ("frame",) and res.least_margin is None
    solver = stress_solver(model)
    assert not any(s.checked for s in solver.sections)
    assert solver.margin_rows(np.ones(4), np.ones(4), model.theta0).shape == (0, 1)


@pytest.fixture(scope="module")
def built_flat():
    return RoverModel(load_rover(BUILT), FLAT)


@pytest.fixture(scope="module")
def built_bump():
    return RoverModel(load_rover(BUILT), load_terrain(BUMP))


def test_a_links_end_sections_carry_its_pin_forces(built_flat):
    """The lower rocker at rest, rooted at its parent pin P_b: at P_b its far side is all but
    the pin and the joint there (−(F_Pb + m·g)); at B_rocker only the pin B (the rocker is
    B's parent: −F_B) and the joint there. Along the rocker: the axial part, no moment."""
    m = built_flat
    c = m.kin.assemble(0.3, m.theta0)
    jf = joint_forces_at(m, c, 0.0, tau=np.zeros(4))
    res = link_stresses_at(m, c, 0.0, tau=np.zeros(4))
    P = m.kin.positions(c, m.theta0)
    e = (P["B_rocker"] - P["P_b"]) / np.linalg.norm(P["B_rocker"] - P["P_b"])
    w = np.array([0.0, -0.05 * GRAVITY])  # the 50 g joints at both ends
    sec = {s.end: s for s in res.sections if s.link == "lower_rocker"}
    assert sec["P_b"].axial == pytest.approx(float(-(jf.forces["P_b"] + w) @ e), rel=1e-9)
    assert sec["B_rocker"].axial == pytest.approx(float((-jf.forces["B"] + w) @ e), rel=1e-9)
    assert abs(sec["P_b"].moment) < 1e-12 and abs(sec["B_rocker"].moment) < 1e-12
    # Its own weight bends it between: the two ends differ by the rod's weight along it.
    rod = RHO * round_area(0.02, 0.0015) * 0.1803 * GRAVITY
    assert sec["P_b"].axial - sec["B_rocker"].axial == pytest.approx(-rod * e[1], rel=1e-9)


@pytest.mark.parametrize("x2", [-0.3, 0.0, 0.25])
def test_far_side_and_root_side_agree_at_speed(built_bump, x2):
    """Rooted elsewhere, the members on the way between the two roots turn round: at their
    ends the far side is the other side, with the same axial force and the opposite moment,
    to the frame's balance (the joint solve's rounding); the other members stay as they are."""
    m = built_bump
    c = assemble_at(m, x2)
    t = m.evaluate(c)
    tau = TractionController(m).solve(t, 0.2, 0.1).tau
    N, f = t.ground_forces(0.2, tau)
    udot = t.udot(0.2, tau)
    res = link_stresses(m, c, None, 0.2, udot, tau, N, f, safety_factor=SAFETY)
    other = StressSolver(m, roots={"bogie": "W2", "upper_rocker": "A",
                                   "lower_rocker": "B_rocker", "fork": "W4", "body": "S_b"})
    jf = joint_forces(m, c, m.theta0, 0.2, udot, tau, N, f)
    alt = other.evaluate(c, m.theta0, 0.2, udot, tau, jf, SAFETY)
    weight = 32.0 * GRAVITY
    turned = [a.near != b.near for a, b in zip(stress_solver(m).sections, other.sections,
                                                  strict=True)]
    assert sum(turned) == 2 * 8  # bogie 1, rockers 2 + 1, fork 1, body 3 members
    for s, o, flip in zip(res.sections, alt.sections, turned, strict=True):
        assert (s.link, s.member, s.end) == (o.link, o.member, o.end)
        assert s.axial == pytest.approx(o.axial, abs=1e-9 * weight)
        assert s.moment == pytest.approx(-o.moment if flip else o.moment, abs=1e-9 * weight)
        assert s.stress == pytest.approx(o.stress, rel=1e-6, abs=1.0)
    for b in res.balance.values():
        assert np.abs(b).max() < 1e-9 * weight
    # The worst section (the body's beam at P_m, the bogie at P_m or the fork at A, by the
    # state) has a few MPa in these 20–25 mm tubes: far below the allowable 184 MPa.
    worst = res.worst
    assert worst.end in ("P_m", "A") and 5e6 < worst.stress < 0.1 * ALLOW
    assert res.least_margin == pytest.approx(1 - worst.stress / ALLOW, rel=1e-12)


def test_the_nlp_rows_are_the_stress_margins(built_bump):
    """margin_rows on the symbolic section forces, evaluated at a state, is σ_allow − σ at
    its worst sign pair; the properties are the section formulas."""
    m = built_bump
    solver = stress_solver(m)
    fn = solver.function
    ins = fn.sx_in()
    out = fn(*ins)
    rows = ca.Function("rows", ins, [solver.margin_rows(out[0], out[1], ins[3], SAFETY)])
    c = assemble_at(m, 0.1)
    t = m.evaluate(c)
    tau = TractionController(m).solve(t, 0.3, -0.1).tau
    N, f = t.ground_forces(0.3, tau)
    udot = t.udot(0.3, tau)
    res = link_stresses(m, c, None, 0.3, udot, tau, N, f, safety_factor=SAFETY)
    jf = joint_forces(m, c, None, 0.3, udot, tau, N, f)
    Fv = np.concatenate([jf.forces[p.name] for p in solver.layout.pins])
    rates = m.rates(c=c, theta=m.theta0)
    r = np.asarray(rows(c, rates["G"], rates["H"], m.theta0, 0.3, udot, tau, Fv)).ravel()
    assert r.shape == (4 * len(res.sections),)
    least = r.reshape(-1, 4).min(axis=1)
    assert least == pytest.approx([ALLOW - s.stress for s in res.sections], rel=1e-9)
    A, I, cc, fy = (np.asarray(v).ravel() for v in solver.properties(m.theta0))
    bogie = [i for i, s in enumerate(solver.sections) if s.link == "bogie"]
    assert A[bogie] == pytest.approx(round_area(0.025, 0.002), rel=1e-12)
    assert I[bogie] == pytest.approx(math.pi * (0.025**4 - 0.021**4) / 64, rel=1e-12)
    assert cc[bogie] == pytest.approx(0.0125) and fy[bogie] == pytest.approx(276.0e6)
    # Against yield itself (safety factor 1, the default) the margins are larger.
    assert link_stresses(m, c, None, 0.3, udot, tau, N, f).least_margin == pytest.approx(
        1 - res.worst.stress / 276.0e6, rel=1e-12)
    with pytest.raises(ArgumentError, match="safety_factor: must be in"):
        solver.margin_rows(out[0], out[1], ins[3], 0.5)
    # The bogie's section force is per side bogie: half the planar link's.
    sec = [s for s in res.sections if s.link == "bogie" and s.end == "W2"][0]
    assert abs(sec.moment) == pytest.approx(abs(tau[1]) / 2, rel=1e-9)
