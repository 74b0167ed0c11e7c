"""Ground forces by Kane's virtual speeds against Lagrange multipliers, and statics."""

import numpy as np
import pytest

from rover_opt.rover.contact import LagrangeContact
from rover_opt.rover.dynamics import GRAVITY
from tests.common import assemble_at

CASES = [(-0.5, 0.2, (1.0, 2.0, 2.0, 1.0)), (-0.15, 0.45, (2.5, -1.0, 3.0, 0.5)),
         (0.1, 0.0, (0.0, 0.0, 0.0, 0.0)), (0.35, 1.2, (-1.0, 4.0, 1.0, 2.0))]


@pytest.fixture(scope="module")
def lagrange(bump_model):
    return LagrangeContact(bump_model)


@pytest.mark.parametrize("x2,u,tau", CASES)
def test_ground_forces_agree_with_lagrange_multipliers(bump_model, lagrange, x2, u, tau):
    m = bump_model
    c = assemble_at(m, x2)
    t = m.evaluate(c)
    tau = np.array(tau)
    N, f = t.ground_forces(u, tau)
    ref = lagrange.solve(c, u, tau)
    scale = np.abs(ref.N).max()
    assert np.allclose(N, ref.N, rtol=0, atol=1e-8 * scale)
    assert np.allclose(f, ref.f, rtol=0, atol=1e-8 * scale)
    assert t.udot(u, tau) == pytest.approx(ref.udot, rel=1e-8, abs=1e-10)


@pytest.mark.parametrize("name", ["cart_model", "rocker_bogie_model", "six_wheeler_model"])
@pytest.mark.parametrize("x2", [-0.4, 0.0, 0.3])
def test_other_rovers_ground_forces_agree_with_lagrange_multipliers(request, name, x2):
    m = request.getfixturevalue(name)
    c = assemble_at(m, x2)
    t = m.evaluate(c)
    tau = np.linspace(1.5, -0.5, m.nw)
    N, f = t.ground_forces(0.7, tau)
    ref = LagrangeContact(m).solve(c, 0.7, tau)
    assert np.allclose(N, ref.N, atol=1e-8 * np.abs(ref.N).max())
    assert np.allclose(f, ref.f, atol=1e-8 * np.abs(ref.N).max())


@pytest.mark.parametrize("name", ["flat_model", "flat_cart", "flat_six_wheeler"])
def test_flat_ground_statics(request, name):
    """At rest with τ = 0: no friction, normal forces carry the weight and balance moments."""
    m = request.getfixturevalue(name)
    th = m.theta0
    c = m.kin.assemble(0.3, th)
    t = m.evaluate(c)
    N, f = t.ground_forces(0.0, np.zeros(m.nw))
    out = m.cg(c=c, theta=th)
    cg, mass = out["cg"], out["mass"]
    weight = float(mass) * GRAVITY
    assert np.allclose(f, 0, atol=1e-9)
    assert N.sum() == pytest.approx(weight, rel=1e-10)
    # Moments about the origin: contact points are (x_j, 0) on flat ground.
    assert (N * c[: m.nw]).sum() == pytest.approx(weight * float(cg[0]), rel=1e-10)
    assert np.all(N > 0)


def test_rocker_bogie_rest_pose_and_statics_follow_design():
    """The rocker-bogie's flat pose (docs/model.md §3.5), and the weight carried by its three
    planar wheels."""
    from rover_opt import RoverModel, load_rover
    from rover_opt.ground.terrain import FLAT
    from tests.common import ROOT
    m = RoverModel(load_rover(ROOT / "configs" / "rocker_bogie.yaml"), FLAT)
    c = m.kin.assemble(0.38, m.theta0)
    P = m.kin.positions(c, m.theta0)
    for name, xy in {"W3": (0.80, 0.10), "W2": (0.38, 0.10), "W1": (0.0, 0.10),
                     "P_rocker": (0.49, 0.32), "P_bogie": (0.22, 0.24),
                     "C_body": (0.41, 0.25)}.items():
        assert np.allclose(P[name], xy, atol=1e-9), name
    N, f = m.evaluate(c).ground_forces(0.0, np.zeros(3))
    out = m.cg(c=c, theta=m.theta0)
    cg, mass = out["cg"], out["mass"]
    assert N.sum() == pytest.approx(float(mass) * GRAVITY, rel=1e-12)
    assert (N * c[:3]).sum() == pytest.approx(float(mass) * GRAVITY * float(cg[0]), rel=1e-12)
    assert np.allclose(f, 0, atol=1e-9)


def test_reference_rover_shares_weight_almost_equally(flat_model):
    """docs/model.md §3.4: at rest the spring shares the weight almost equally over the six
    wheels."""
    m = flat_model
    t = m.evaluate(m.kin.assemble(0.3, m.theta0))
    N, _ = t.ground_forces(0.0, np.zeros(4))
    per_wheel = N / m.counts
    assert per_wheel.max() / per_wheel.min() < 1.1


@pytest.fixture(scope="module")
def flat_cart():
    from rover_opt import RoverModel, rover_from_dict
    from rover_opt.ground.terrain import FLAT
    from tests.common import cart_dict
    return RoverModel(rover_from_dict(cart_dict()), FLAT)


@pytest.fixture(scope="module")
def flat_six_wheeler():
    from rover_opt import RoverModel, load_rover
    from rover_opt.ground.terrain import FLAT
    from tests.common import ROOT
    return RoverModel(load_rover(ROOT / "configs" / "six_wheeler.yaml"), FLAT)


def test_cart_statics_closed_form(flat_cart):
    """Two supports: N_front = W·a/L, N_rear = W·(L − a)/L."""
    m = flat_cart
    t = m.evaluate(m.kin.assemble(0.6, m.theta0))
    N, _ = t.ground_forces(0.0, np.zeros(2))
    body, wheels = 12.0 * GRAVITY, 1.0 * GRAVITY
    assert N[1] == pytest.approx(body * 0.25 / 0.6 + wheels, rel=1e-12)
    assert N[0] == pytest.approx(body * 0.35 / 0.6 + wheels, rel=1e-12)
