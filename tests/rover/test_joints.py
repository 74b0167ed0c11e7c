"""Pin forces (rover_opt.rover.joints) against Newton–Euler balances written here, statics on
flat ground, and the pins the description gives every shipped rover."""

from dataclasses import replace

import numpy as np
import pytest

from rover_opt import RoverModel, load_rover, rover_from_dict
from rover_opt.ground.terrain import FLAT
from rover_opt.rover.description import PointDef
from rover_opt.rover.dynamics import GRAVITY
from rover_opt.rover.joints import PinsUndefined, joint_forces, joint_forces_at, pin_layout
from rover_opt.rover.traction import TractionController
from tests.common import ROOT, assemble_at, cart_dict

# The bump of configs/bump.yaml, written out here so that the contact frames are independent
# of the model: y = h·exp(−(x/w)²).
BUMP_H = BUMP_W = 0.225

# The frames of CEDRA and the rocker-bogie by hand from docs/model.md §3.4–3.5, with the
# documented convention (the force is the parent's on the child: +1 where this frame is the
# child, −1 where it is the parent). "spring": the spring ends on the frame, with the sign of
# T·R̂ (R = to − from) acting there; "motors": wheel index → sign of τ_j on this frame.
# Wheels are added by `frames_with_wheels`.
CEDRA_FRAMES = {
    "psi": {"angle": "psi", "masses": [("C_body", "m_body", "I_body")],
            "pins": {"W1": -1, "P_m": -1, "P_a": -1, "P_b": -1}, "spring": {"S_b": 1},
            "motors": {0: 1}},
    "theta_b": {"angle": "theta_b", "pins": {"P_m": 1, "W2": -1, "W3": -1},
                "motors": {1: 1, 2: 1}},
    "alpha": {"angle": "alpha", "pins": {"P_a": 1, "A": -1}, "spring": {"S_a": -1}},
    "beta": {"angle": "beta", "masses": [("C_fork", "m_fork", "I_fork")],
             "pins": {"A": 1, "B": 1, "W4": -1}, "motors": {3: 1}},
    "gamma": {"angle": "gamma", "pins": {"P_b": 1, "B": -1}},
}
ROCKER_BOGIE_FRAMES = {
    "psi": {"angle": "psi", "masses": [("C_body", "m_body", "I_body")],
            "pins": {"W3": -1, "P_bogie": -1}, "motors": {2: 1}},
    "theta_b": {"angle": "theta_b", "pins": {"P_bogie": 1, "W1": -1, "W2": -1},
                "motors": {0: 1, 1: 1}},
}
# Pins whose removal cuts the rover in two, with the frames on the child's side.
CEDRA_CUTS = {"P_m": ["theta_b", "w2", "w3"], "W1": ["w1"], "W2": ["w2"], "W3": ["w3"],
              "W4": ["w4"]}
ROCKER_BOGIE_CUTS = {"P_bogie": ["theta_b", "w1", "w2"], "W1": ["w1"], "W2": ["w2"],
                     "W3": ["w3"]}
STATES = (-0.3, 0.0, 0.25)  # m, the reference wheel on the bump's foot, crest and descent
U, UDOT = 0.2, 0.1          # m/s, m/s²
FD_STEP = 2e-3              # m of the reference abscissa


def frames_with_wheels(frames: dict, counts: list[int]) -> dict:
    out = dict(frames)
    for j, n in enumerate(counts):
        out[f"w{j + 1}"] = {"wheel": j, "count": n, "pins": {f"W{j + 1}": 1}, "motors": {j: -1}}
    return out


def ground(x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contact point, ê_t and n̂ of the bump at abscissa x."""
    y = BUMP_H * np.exp(-((x / BUMP_W) ** 2))
    dy = -2 * x / BUMP_W**2 * y
    s = np.hypot(1.0, dy)
    return np.array([x, y]), np.array([1.0, dy]) / s, np.array([-dy, 1.0]) / s


def cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def motion(model: RoverModel, c0: np.ndarray, u: float, udot: float) -> dict:
    """Positions, accelerations (m/s²) of every point, angular accelerations (rad/s²) of every
    angle and wheel spin, by 5-point differences of re-assembled poses along the route."""
    th, ref, nw = model.theta0, model.kin.ref, model.nw
    s0, h = c0[ref], FD_STEP
    poses = [model.kin.assemble(s0 + k * h, th, guess=c0, tol=1e-14) for k in (-2, -1, 0, 1, 2)]
    P = [model.kin.positions(c, th) for c in poses]

    def d1(v: list) -> np.ndarray:
        return (v[0] - 8 * v[1] + 8 * v[3] - v[4]) / (12 * h)

    def d2(v: list) -> np.ndarray:
        return (-v[0] + 16 * v[1] - 30 * v[2] + 16 * v[3] - v[4]) / (12 * h**2)

    R = model.rover
    W = [[p[w.centre] for p in P] for w in R.wheels]
    # u is the reference centre's speed along its path: u = ρ·ṡ with ρ = |dW_ref/ds|.
    w1, w2 = d1(W[ref]), d2(W[ref])
    rho = np.linalg.norm(w1)
    drho = w1 @ w2 / rho
    sd = u / rho
    sdd = (udot - drho * sd**2) / rho
    acc = {n: d2([p[n] for p in P]) * sd**2 + d1([p[n] for p in P]) * sdd for n in P[0]}
    alpha = {}
    for i, a in enumerate(R.angles):
        q = [c[nw + i] for c in poses]
        alpha[a] = d2(q) * sd**2 + d1(q) * sdd
    r = model.param(R.wheel_radius)
    for j in range(nw):
        # Rolling: φ̇_j = −|dW_j/dt|/r (every wheel moves forward here).
        v1, v2 = d1(W[j]), d2(W[j])
        speed = np.linalg.norm(v1)
        alpha[j] = -(v1 @ v2 / speed * sd**2 + speed * sdd) / r
    return {"pos": P[2], "acc": acc, "alpha": alpha, "c": poses[2]}


def balances(model, frames, mot, tau, N, f, forces):
    """Per frame: (m·a − F_external, I·α + moments of m·a − M_external) about the origin, and
    the residual of its balance with the reported pin forces."""
    R, pos, acc = model.rover, mot["pos"], mot["acc"]
    par = dict(zip(R.parameter_names, model.theta0, strict=True))
    spring_pull = np.zeros(2)
    if R.springs:
        sp = R.springs[0]
        Rv = pos[sp.b] - pos[sp.a]
        L = np.linalg.norm(Rv)
        spring_pull = par[sp.stiffness] * (L - par[sp.free_length]) * Rv / L
    out = {}
    for name, fr in frames.items():
        need_F, need_M = np.zeros(2), 0.0
        if "wheel" in fr:
            j = fr["wheel"]
            X = pos[R.wheels[j].centre]
            masses = [(X, fr["count"] * par["m_wheel"], fr["count"] * par["I_wheel"],
                       mot["alpha"][j], acc[R.wheels[j].centre])]
            gp, et, n = ground(mot["c"][j])
            assert np.allclose(gp + par["r"] * n, X, atol=1e-12)  # the centre is r off the ground
            Fc = f[j] * et + N[j] * n
            need_F -= Fc
            need_M -= cross(gp, Fc)
        else:
            masses = [(pos[com], par[m], par[inertia], mot["alpha"][fr["angle"]], acc[com])
                      for com, m, inertia in fr.get("masses", [])]
        for X, m, inertia, al, a in masses:
            need_F += m * a - m * np.array([0.0, -GRAVITY])
            need_M += inertia * al + cross(X, m * a) - cross(X, [0.0, -m * GRAVITY])
        for pt, sgn in fr.get("spring", {}).items():
            need_F -= sgn * spring_pull
            need_M -= cross(pos[pt], sgn * spring_pull)
        for j, sgn in fr.get("motors", {}).items():
            need_M -= sgn * tau[j]
        pin_F = sum((sgn * forces[p] for p, sgn in fr["pins"].items()), np.zeros(2))
        pin_M = sum(cross(pos[p], sgn * forces[p]) for p, sgn in fr["pins"].items())
        out[name] = (need_F, need_M, pin_F - need_F, pin_M - need_M)
    return out


@pytest.fixture(scope="module", params=["cedra", "rocker_bogie"])
def rover_case(request, bump_model, rocker_bogie_model):
    if request.param == "cedra":
        return bump_model, frames_with_wheels(CEDRA_FRAMES, [1, 2, 2, 1]), CEDRA_CUTS
    return (rocker_bogie_model, frames_with_wheels(ROCKER_BOGIE_FRAMES, [2, 2, 2]),
            ROCKER_BOGIE_CUTS)


@pytest.mark.parametrize("x_ref", STATES)
def test_every_frame_balances_with_the_pin_forces_at_speed(rover_case, x_ref):
    """Newton–Euler of every body, link and wheel, with accelerations from finite differences
    of the kinematics, closes with the reported pin forces (+F on the child, −F on the
    parent), and each cut pin's force is what the bodies on either side need."""
    model, frames, cuts = rover_case
    c = assemble_at(model, x_ref)
    t = model.evaluate(c)
    tau = TractionController(model).solve(t, U, UDOT).tau
    N, f = t.ground_forces(U, tau)
    udot = t.udot(U, tau)
    assert udot == pytest.approx(UDOT, abs=1e-9)  # the QP met eq. 54 at the wanted u̇
    res = joint_forces(model, c, None, U, udot, tau, N, f)
    assert set(res.forces) == {p for fr in frames.values() for p in fr["pins"]}
    mot = motion(model, c, U, udot)
    weight = float(model.cg(c=c, theta=model.theta0)["mass"]) * GRAVITY
    bal = balances(model, frames, mot, tau, N, f, res.forces)
    worst_F = max(np.abs(b[2]).max() for b in bal.values())
    worst_M = max(abs(b[3]) for b in bal.values())
    assert worst_F < 1e-7 * weight, bal
    assert worst_M < 1e-7 * weight * 1.0, bal  # N·m: the weight times a metre
    # Each side of a cut pin, from its own bodies alone: the child's side needs +F from the
    # parent, the parent's side −F from the child (equal and opposite).
    for pin, side in cuts.items():
        child = sum((bal[k][0] for k in side), np.zeros(2))
        parent = sum((bal[k][0] for k in frames if k not in side), np.zeros(2))
        assert np.allclose(child, res.forces[pin], atol=1e-7 * weight), pin
        assert np.allclose(parent, -res.forces[pin], atol=1e-7 * weight), pin
    if model.rover.name == "cedra":
        # The lower rocker is a massless link with two pins: its force runs along P_b–B.
        d = mot["pos"]["B"] - mot["pos"]["P_b"]
        F = res.forces["B"]
        assert abs(cross(d, F)) < 1e-9 * weight * np.linalg.norm(d)
        assert np.allclose(res.forces["P_b"], F, atol=1e-9 * weight)
    assert res.defect_force < 1e-9 * weight and res.defect_moment < 1e-9 * weight


@pytest.fixture(scope="module")
def flat_models(flat_model):
    out = {"cedra": flat_model, "cart": RoverModel(rover_from_dict(cart_dict()), FLAT)}
    for name in ("rocker_bogie", "six_wheeler"):
        out[name] = RoverModel(load_rover(ROOT / "configs" / f"{name}.yaml"), FLAT)
    return out


@pytest.mark.parametrize("name", ["cedra", "rocker_bogie", "six_wheeler", "cart"])
def test_flat_ground_statics(flat_models, name):
    """At rest with τ = 0: each axle carries the wheel's load less the wheel's own weight, and
    the root body's pins (with the spring on it) hold up its weight with no net moment."""
    m = flat_models[name]
    R, th = m.rover, m.theta0
    c = m.kin.assemble(0.3, th)
    N, f = m.evaluate(c).ground_forces(0.0, np.zeros(m.nw))
    res = joint_forces(m, c, None, 0.0, 0.0, np.zeros(m.nw), N, f)
    mw = m.param("m_wheel") if "m_wheel" in R.parameters else 1.0
    for j, w in enumerate(R.wheels):
        F = res.forces[w.centre]
        assert F[1] == pytest.approx(w.count * mw * GRAVITY - N[j], abs=1e-9 * N.sum())
        assert abs(F[0]) < 1e-9 * N.sum()
    pos = m.kin.positions(c, th)
    root = R.wheels[R.root_index].carrier
    body = [b for b in R.bodies if b.angle == root]
    mass = sum(m.param(b.mass) for b in body)
    com = pos[body[0].com]
    on_body = [(-res.forces[p.name], pos[p.points[0]]) for p in res.pins if p.parent == root]
    for sp in R.springs:
        Rv = pos[sp.b] - pos[sp.a]
        L = np.linalg.norm(Rv)
        pull = m.param(sp.stiffness) * (L - m.param(sp.free_length)) * Rv / L
        for pt, F in ((sp.a, pull), (sp.b, -pull)):
            if R.points[pt].angle == root:
                on_body.append((F, pos[pt]))
    total = sum(F for F, _ in on_body)
    assert total == pytest.approx([0.0, mass * GRAVITY], abs=1e-9 * mass * GRAVITY)
    assert abs(sum(cross(X - com, F) for F, X in on_body)) < 1e-9 * mass * GRAVITY


def test_cedra_bogie_pivot_carries_the_bogie_wheels(flat_model):
    """docs/model.md §3.4: 52.5 N on each of the four bogie wheels at rest; the body presses
    the bogie down at P_m with their loads less their weight."""
    m = flat_model
    c = m.kin.assemble(0.3, m.theta0)
    res = joint_forces_at(m, c, 0.0, tau=np.zeros(4))
    N, _ = m.evaluate(c).ground_forces(0.0, np.zeros(4))
    wheels = 4 * 1.5 * GRAVITY
    assert res.forces["P_m"][1] == pytest.approx(-(N[1] + N[2] - wheels), rel=1e-12)
    assert res.forces["P_m"][1] == pytest.approx(-(4 * 52.5 - wheels), abs=0.2)
    assert abs(res.forces["P_m"][0]) < 1e-9


def test_rocker_bogie_pivot_and_cart_axles_in_closed_form(flat_models):
    """docs/model.md §3.5: 46.7 N (rear) and 58.6 N (middle) per physical wheel at rest, both on
    the bogie; the cart's axles share the body's weight by the lever rule."""
    m = flat_models["rocker_bogie"]
    c = m.kin.assemble(0.38, m.theta0)
    N, _ = m.evaluate(c).ground_forces(0.0, np.zeros(3))
    F = joint_forces_at(m, c, 0.0, tau=np.zeros(3)).forces["P_bogie"]
    wheels = 4 * 1.5 * GRAVITY
    assert F[1] == pytest.approx(-(N[0] + N[1] - wheels), rel=1e-12)
    assert F[1] == pytest.approx(-(2 * 46.7 + 2 * 58.6 - wheels), abs=0.3)
    cart = flat_models["cart"]
    res = joint_forces_at(cart, cart.kin.assemble(0.6, cart.theta0), 0.0, tau=np.zeros(2))
    body = 12.0 * GRAVITY
    assert res.forces["R"][1] == pytest.approx(-body * 0.35 / 0.6, rel=1e-12)
    assert res.forces["F"][1] == pytest.approx(-body * 0.25 / 0.6, rel=1e-12)


@pytest.mark.parametrize("name", ["six_wheeler_model", "cart_model"])
def test_other_rovers_balance_on_the_bump(request, name):
    """Every frame's balance holds to rounding (the system's residual) at speed and torque."""
    m = request.getfixturevalue(name)
    c = assemble_at(m, 0.1)
    res = joint_forces_at(m, c, 0.4, udot=-0.2)
    weight = float(m.cg(c=c, theta=m.theta0)["mass"]) * GRAVITY
    assert res.defect_force < 1e-9 * weight and res.defect_moment < 1e-9 * weight
    assert len(res.forces) == len(res.pins) == len(pin_layout(m.rover).pins)


def test_pins_come_from_the_description():
    cedra = pin_layout(load_rover(ROOT / "configs" / "cedra.yaml"))
    assert [(p.name, p.parent, p.child) for p in cedra.pins] == [
        ("P_m", "psi", "theta_b"), ("P_a", "psi", "alpha"), ("P_b", "psi", "gamma"),
        ("A", "alpha", "beta"), ("B", "gamma", "beta"), ("W1", "psi", "wheel w1"),
        ("W2", "theta_b", "wheel w2"), ("W3", "theta_b", "wheel w3"), ("W4", "beta", "wheel w4")]
    assert cedra.pins[4].points == ("B", "B_rocker")
    rb = pin_layout(load_rover(ROOT / "configs" / "rocker_bogie.yaml"))
    # Body and rocker are one frame: P_rocker is no joint (docs/model.md §3.5).
    assert [p.name for p in rb.pins] == ["P_bogie", "W1", "W2", "W3"]
    six = load_rover(ROOT / "configs" / "six_wheeler.yaml")
    assert [(p.name, p.parent, p.child) for p in pin_layout(six).pins][0] == \
        ("P_arm", "psi", "theta_a")
    assert [p.name for p in pin_layout(rover_from_dict(cart_dict())).pins] == ["R", "F"]
    # Three frames at one point: one pin per child, named by point and child.
    three = replace(six, angles={**six.angles, "delta": 0.0},
                    points={**six.points, "Q": PointDef("P_arm", "delta", (0.1, 0.0))})
    names = [p.name for p in pin_layout(three).pins]
    assert names[:2] == ["P_arm/theta_a", "P_arm/delta"]
    # A frame hung on a world offset is joined to nothing: refused, not guessed.
    loose = replace(six, angles={**six.angles, "delta": 0.0},
                    points={**six.points, "Q": PointDef("W1", None, (0.1, 0.0)),
                            "Q2": PointDef("Q", "delta", (0.1, 0.0))})
    with pytest.raises(PinsUndefined, match="'delta' is not connected"):
        pin_layout(loose)


def test_inspect_says_why_when_the_pins_are_undefined(bump_model, monkeypatch):
    """inspect of a rover whose description leaves its pins open still answers, with the
    reason in place of the forces (not an internal error)."""
    import rover_opt.analysis.state as state

    def undefined(*a, **k):
        raise PinsUndefined("spring 's' ends at 'Q', a world offset on no frame")

    monkeypatch.setattr(state, "joint_forces", undefined)
    out = state.inspect_state(bump_model, 0.0, progress=False)
    assert out["joints"] is None and "world offset" in out["joints_undefined"]
    assert out["traction"]["feasible"] in (True, False)


def test_inspect_state_reports_the_joints(bump_model):
    from rover_opt.analysis.state import assemble_on_route, inspect_state
    m = bump_model
    out = inspect_state(m, 0.1)
    assert list(out)[-1] == "joints"
    assert list(out["joints"]) == ["P_m", "P_a", "P_b", "A", "B", "W1", "W2", "W3", "W4"]
    c = assemble_on_route(m, 0.1)
    t = m.evaluate(c)
    tau = np.array(out["traction"]["tau_qp"])
    N, f = t.ground_forces(out["u"], tau)
    ref = joint_forces(m, c, None, out["u"], t.udot(out["u"], tau), tau, N, f)
    for k, F in ref.forces.items():
        assert [out["joints"][k]["x"], out["joints"][k]["y"]] == pytest.approx(F, abs=1e-9)
