import numpy as np
import pytest

from rover_opt.analysis.simulate import forward_dynamics, inverse_dynamics, speed_limit
from rover_opt.rover.traction import TractionController


def test_coasting_over_the_bump_conserves_energy(bump_model):
    """τ = 0 forward run: kinetic + gravity + spring energy constant to 1e-6 relative."""
    m = bump_model
    res = forward_dynamics(m, controller="coast", u0=2.2, dt=2e-3, t_max=3.0)
    d = res.data
    assert res.reached_end
    E = d["kinetic"] + d["V_gravity"] + d["V_spring"]
    # Relative to the energy that is exchanged (kinetic at the start).
    drift = np.abs(E - E.iloc[0]).max() / d["kinetic"].iloc[0]
    assert drift < 1e-6
    # The run really went over the bump: kinetic energy dipped substantially.
    assert d["kinetic"].min() < 0.7 * d["kinetic"].iloc[0]


@pytest.mark.parametrize("name,u0", [("cart_model", 1.5), ("six_wheeler_model", 2.2)])
def test_coasting_rovers_conserve_energy(request, name, u0):
    """The cart, and the six-wheeler, whose sprung arm exchanges spring energy on the bump."""
    res = forward_dynamics(request.getfixturevalue(name), controller="coast", u0=u0,
                           dt=2e-3, t_max=3.0)
    d = res.data
    E = d["kinetic"] + d["V_gravity"] + d["V_spring"]
    assert np.abs(E - E.iloc[0]).max() / d["kinetic"].iloc[0] < 1e-6


def test_inverse_run_qp_is_feasible_and_cheaper_than_equal(bump_model, bump_route):
    res = inverse_dynamics(bump_model, route=bump_route)
    d = res.data
    assert res.success and not res.infeasible_qp
    assert (d["power_qp"] <= d["power_eq"] + 1e-9).all()
    # Equation of motion holds for the QP torques at every node (u̇ = 0).
    T = bump_route.terms
    tau = d[[f"tau_qp_{w}" for w in bump_model.rover.wheel_names]].to_numpy()
    lhs = np.einsum("ij,ij->i", tau, T.E)
    rhs = d["N_u2"] + d["gW"] + d["kK"]
    assert np.allclose(lhs, rhs, atol=1e-6)
    # Equal torques slip on the rear wheel coming down the bump (reported, not raised).
    assert res.infeasible_equal and "w1 slip" in " ".join(res.infeasible_equal)


def test_forward_pi_run_marks_events_and_can_stop_at_the_first(bump_model):
    full = forward_dynamics(bump_model, dt=5e-3)
    assert full.reached_end and full.events
    t0 = full.events[0][0]
    first = forward_dynamics(bump_model, dt=5e-3, stop_at_first=True)
    assert first.stopped_early and not first.reached_end
    assert first.data["t"].iloc[-1] == pytest.approx(t0, abs=1e-9)
    # The PI controller holds the drive speed on flat ground before the bump.
    d = full.data
    flat = d[(d["t"] > 3.0) & (d["x_w4"] < -0.9)]
    assert np.allclose(flat["u"], 0.2, atol=2e-3)


def test_qp_beats_any_feasible_random_torque(bump_model, bump_route):
    tc = TractionController(bump_model)
    rng = np.random.default_rng(1)
    t = bump_route.state(300)
    best = tc.solve(t, 0.2)
    assert best.feasible
    E = t.E
    feasible = 0
    for _ in range(300):
        tau = best.tau + rng.normal(0, 0.3, 4)
        tau += (best.tau @ E - tau @ E) * E / (E @ E)  # stay on the eq. 54 hyperplane
        r = tc.assess(t, 0.2, tau)
        if r.feasible:
            feasible += 1
            assert r.power >= best.power - 1e-9
    # The comparison is not empty: many random torques are feasible, none is cheaper.
    assert feasible >= 50, feasible


def test_infeasible_traction_is_reported_not_raised(bump_model, bump_route):
    tc = TractionController(bump_model, mu=0.05)
    r = tc.solve(bump_route.state(300), 0.2)
    assert not r.feasible
    assert any(v.kind == "slip" for v in r.violations)


@pytest.mark.slow
def test_speed_limit(bump_model):
    sl = speed_limit(bump_model, step=1e-2)
    assert sl.qp_speed is not None and sl.qp_speed > 0.2
    assert sl.equal_speed is None or sl.equal_speed < sl.qp_speed
    if sl.equal_speed is None:
        assert sl.equal_mu_needed > bump_model.rover.ground.mu


def test_peak_mode_minimizes_the_largest_physical_wheel_torque(bump_model, bump_route):
    loss = TractionController(bump_model)
    peak = TractionController(bump_model, objective="peak")
    n = bump_model.counts
    for i in (250, 300, 380):
        t = bump_route.state(i)
        a, b = loss.solve(t, 0.2), peak.solve(t, 0.2)
        assert a.feasible and b.feasible
        assert np.abs(b.tau / n).max() <= np.abs(a.tau / n).max() + 1e-7
        assert b.power >= a.power - 1e-9
        assert b.tau @ t.E == pytest.approx(a.tau @ t.E, rel=1e-9)
