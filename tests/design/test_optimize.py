"""The design NLP against things it does not compute itself."""

import numpy as np
import pytest

from rover_opt import RoverModel, load_terrain, rover_from_dict
from rover_opt.design.limits import Limits
from rover_opt.design.nlp import DesignProblem, DesignVariable
from rover_opt.rover.traction import TractionController
from tests.common import BUMP, cart_dict


def _node_energy(model, xs, theta, speed, limits):
    """Σ_i w_i·P_i·ρ_i/u with the traction QP at every node: what the NLP integrates."""
    C = model.kin.march(xs, theta)
    T = model.evaluate_route(C, theta)
    tc = TractionController(model, mu=limits.mu, N_min=limits.N_min)
    ds = np.diff(xs)
    w = np.zeros(len(xs))
    w[:-1] += ds / 2
    w[1:] += ds / 2
    P = [tc.solve(T.at(i), speed).power for i in range(len(xs))]
    return float(np.sum(w * np.array(P) / T.g_s) / speed)


def test_design_gradient_agrees_with_finite_differences(bump_model):
    """With the design fixed by equal bounds, the bound multipliers are the gradient of the
    optimal energy with respect to the design; the simulator's QPs give it by differences."""
    m = bump_model
    lim = Limits.for_rover(m.rover)
    lo, hi = m.kin.route(m.theta0)
    xs = np.linspace(lo, hi, 40)
    names = ["l2", "l5", "l12", "k"]
    vs = [DesignVariable(n, m.param(n), m.param(n), m.param(n)) for n in names]
    res = DesignProblem(m, vs, xs, 0.2, lim).solve({"energy": 1.0}, tol=1e-10)
    assert res.success
    assert res.objectives["energy"] == pytest.approx(_node_energy(m, xs, m.theta0, 0.2, lim),
                                                     rel=1e-7)
    for n in names:
        h = 1e-5 * max(1.0, m.param(n))
        fd = (_node_energy(m, xs, m.theta(**{n: m.param(n) + h}), 0.2, lim)
              - _node_energy(m, xs, m.theta(**{n: m.param(n) - h}), 0.2, lim)) / (2 * h)
        assert res.design_gradient[n] == pytest.approx(fd, rel=1e-4, abs=1e-6), n


@pytest.fixture(scope="module")
def cart():
    return RoverModel(rover_from_dict(cart_dict()), load_terrain(BUMP))


CART_LIMITS = Limits(N_min=0.0, mu=0.6, clearance=None, transmission_deg=None, wheel_gap=None)


def _cart_solve(m, nodes, lower, upper, objective):
    """The cart's body mass as the only design variable."""
    lo, hi = m.kin.route(m.theta0)
    xs = np.linspace(lo, hi, nodes)
    vs = [DesignVariable("m_body", 12.0, lower, upper)]
    res = DesignProblem(m, vs, xs, 0.2, CART_LIMITS).solve({objective: 1.0}, tol=1e-9)
    return res, xs


def test_known_optimum_lightest_body_costs_least_energy(cart):
    """Lifting the cart over the bump costs more the heavier its body: the optimum is the
    lower bound of the body mass, and the NLP's energy there is the simulator's."""
    m, lim = cart, CART_LIMITS
    res, xs = _cart_solve(m, 40, 5.0, 20.0, "energy")
    assert res.success
    assert res.design["m_body"] == pytest.approx(5.0, abs=1e-6)
    e5 = _node_energy(m, xs, m.theta(m_body=5.0), 0.2, lim)
    assert res.objectives["energy"] == pytest.approx(e5, rel=1e-6)
    assert _node_energy(m, xs, m.theta(m_body=6.0), 0.2, lim) > e5


def test_peak_torque_nlp_matches_the_per_state_least_peak(cart):
    """Peak torque decouples over nodes: the epigraph optimum equals the largest per-state
    least-peak torque of the traction controller."""
    m = cart
    res, xs = _cart_solve(m, 30, 12.0, 12.0, "peak_torque")
    assert res.success
    C = m.kin.march(xs, m.theta0)
    T = m.evaluate_route(C, m.theta0)
    tc = TractionController(m, objective="peak")
    peak = max(np.abs(tc.solve(T.at(i), 0.2).tau / m.counts).max()
               for i in range(len(xs)))
    assert res.objectives["peak_torque"] == pytest.approx(peak, rel=1e-5)
