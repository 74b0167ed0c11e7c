"""Every term of eq. 54 against something independent of how it was computed."""

import numpy as np
import pytest

from rover_opt.rover.dynamics import GRAVITY
from tests.common import assemble_at

X2 = [-0.55, -0.3, -0.1, 0.05, 0.2, 0.45]


def _neighbours(model, c, h):
    """States a step h of arc length σ before and after c (re-assembled, not extrapolated)."""
    th = model.theta0
    g_s = model.evaluate(c, th).g_s
    ref = model.kin.ref
    out = []
    for sgn in (-1, 1):
        G = model.kin.rates(c, th)
        guess = c + sgn * h * G
        out.append(model.kin.assemble(c[ref] + sgn * h * g_s, th, guess))
    return out, g_s


def _sigma_derivative(model, c, f, h=1e-5):
    """d f / dσ by a central difference along the closed-chain path (σ to 2nd order)."""
    (cm, cp), _ = _neighbours(model, c, h)
    th = model.theta0
    ref = model.kin.ref
    # The exact σ-distance between the neighbours, from ρ at the three points.
    rho = [1 / model.evaluate(x, th).g_s for x in (cm, c, cp)]
    ds = (cp[ref] - cm[ref]) * (rho[0] + 4 * rho[1] + rho[2]) / 6
    return (f(cp) - f(cm)) / ds


@pytest.fixture(params=["bump_model", "cart_model", "rocker_bogie_model", "six_wheeler_model"])
def rover(request):
    return request.getfixturevalue(request.param)


@pytest.fixture(params=X2)
def state(rover, request):
    """(model, assembled c, terms at c) for every rover at every x2 of X2."""
    c = assemble_at(rover, request.param)
    return rover, c, rover.evaluate(c)


def test_N_is_half_dM_dsigma(state):
    m, c, t = state
    dM = _sigma_derivative(m, c, lambda x: m.evaluate(x).M)
    assert t.N == pytest.approx(0.5 * dM, rel=1e-5, abs=1e-5 * t.M)


def test_W_and_K_are_potential_gradients(state):
    m, c, t = state
    dVg = _sigma_derivative(m, c, lambda x: float(m.potential(c=x, theta=m.theta0)["V_gravity"]))
    dVs = _sigma_derivative(m, c, lambda x: float(m.potential(c=x, theta=m.theta0)["V_spring"]))
    assert GRAVITY * t.W == pytest.approx(dVg, rel=1e-6, abs=1e-6)
    assert t.kK == pytest.approx(dVs, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("x2", [-0.3, 0.1])
def test_M_equals_kinetic_energy_from_finite_difference_velocities(bump_model, x2):
    """M = Σ m|dX/dσ|² + I(dθ/dσ)², the velocities taken from positions only (numeric),
    equals the symbolic M (pinocchio's check: symbolic = numeric)."""
    m = bump_model
    R, th = m.rover, m.theta0
    c = assemble_at(m, x2)
    (cm, cp), g_s = _neighbours(m, c, 1e-6)
    Pm, Pp = m.kin.positions(cm, th), m.kin.positions(cp, th)
    dsig = 2e-6
    total = 0.0
    for b in R.bodies:
        v = (Pp[b.com] - Pm[b.com]) / dsig
        w = (cp - cm)[m.nw + list(R.angles).index(b.angle)] / dsig
        total += m.param("m_" + b.name) * v @ v + m.param("I_" + b.name) * w**2
    r = m.param("r")
    rho = np.asarray(m.kin.rho_fun(c=c, theta=th)["rho"]).ravel()
    for j, w in enumerate(R.wheels):
        v = (Pp[w.centre] - Pm[w.centre]) / dsig
        spin = rho[j] * (cp[j] - cm[j]) / dsig / r
        total += w.count * (m.param("m_wheel") * v @ v + m.param("I_wheel") * spin**2)
    assert m.evaluate(c).M == pytest.approx(total, rel=1e-7)


def test_E_on_flat_ground_is_one_over_r(flat_model):
    m = flat_model
    t = m.evaluate(m.kin.assemble(0.2, m.theta0))
    assert np.allclose(t.E, 1 / m.param("r"), rtol=1e-12)
    assert t.W == pytest.approx(0, abs=1e-12) and t.kK == pytest.approx(0, abs=1e-10)
    assert t.N == pytest.approx(0, abs=1e-10)


def test_route_map_equals_single_state_evaluation(bump_model, bump_route):
    m = bump_model
    for i in (0, 150, 400, len(bump_route.xs) - 1):
        t, s = m.evaluate(bump_route.C[i]), bump_route.state(i)
        for k in ("M", "N", "W", "kK", "E", "Ntau", "fx2", "G", "g_s"):
            assert np.allclose(getattr(s, k), getattr(t, k), rtol=1e-12, atol=1e-12), k


@pytest.mark.parametrize("x2", [-0.3, 0.1, 0.4])
def test_spring_term_with_initial_tension_is_its_force_times_the_length_rate(x2):
    """An extension spring's initial tension F_i: kK = (F_i + k·(L − l0))·dL/dσ, with L from
    the points' positions on re-assembled neighbours (not from the spring element)."""
    from rover_opt import RoverModel, load_rover, load_terrain, rover_from_dict
    from tests.common import BUMP, CEDRA

    d = load_rover(CEDRA).to_dict()
    d["springs"][0]["initial_tension"] = 7.5
    m = RoverModel(rover_from_dict(d), load_terrain(BUMP))
    c = assemble_at(m, x2)

    def length(x):
        P = m.kin.positions(x, m.theta0)
        return float(np.linalg.norm(P["S_a"] - P["S_b"]))

    L, k, l0 = length(c), m.param("k"), m.param("l0")
    expect = (7.5 + k * (L - l0)) * _sigma_derivative(m, c, length)
    assert m.evaluate(c).kK == pytest.approx(expect, rel=1e-6)
    plain = RoverModel(load_rover(CEDRA), load_terrain(BUMP))
    # F_i adds F_i·dL/dσ to the paper's k·(L − l0)·dL/dσ.
    assert m.evaluate(c).kK - plain.evaluate(c).kK == pytest.approx(
        7.5 * _sigma_derivative(m, c, length), rel=1e-6)
