"""μ_req along a route, batched (analysis.friction_batch), against the per-state LPs
(FrictionSolver.at): the same value at every state of the shipped routes, infinite where the
per-state path is, and the per-state path as fallback where a mapped call fails."""

import numpy as np
import pytest

from rover_opt import RoverModel, load_terrain
from rover_opt.analysis import friction_batch
from rover_opt.analysis.friction import FrictionSolver, exact_model
from rover_opt.core.compiled import use_kernels
from tests.common import ROOT

# Both paths stop when an LP certifies that no torques beat the best ratio by 1e-7
# (relative): their values may differ by that much, and by LP rounding where μ_req ≈ 0.
RTOL, ATOL = 1e-7, 1e-9


def _route(model, n=300, theta=None):
    th = model.theta0 if theta is None else theta
    xs = np.linspace(*model.kin.route(th), n)
    C = model.kin.march(xs, th)
    return model.evaluate_route(C, th)


def _both(solver, T, u, udot=0.0):
    new = solver.route(T, u, udot)
    with use_kernels(False):
        old = solver.route(T, u, udot)
    return new, old


def _same(new, old):
    for a, b in zip(new[:2], old[:2], strict=True):
        assert np.array_equal(np.isfinite(a), np.isfinite(b))
        fin = np.isfinite(b)
        np.testing.assert_allclose(a[fin], b[fin], rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(new[3], old[3])  # equal torques are explicit


@pytest.fixture(scope="module")
def step_model(cedra):
    return exact_model(RoverModel(cedra, load_terrain(ROOT / "configs" / "step.yaml")))


@pytest.mark.parametrize("speed", [0.0, 0.3])
def test_batched_mu_required_equals_the_per_state_lps_over_the_bump(bump_model, speed):
    T = _route(bump_model)
    new, old = _both(FrictionSolver(bump_model), T, speed)
    _same(new, old)
    assert 0.05 < np.max(new[0]) < np.max(new[1])  # a real need, below the equal torques'


def test_batched_mu_required_on_a_step_with_its_kinks(step_model):
    _same(*_both(FrictionSolver(step_model), _route(step_model), 0.0))


def test_batched_mu_required_of_the_six_wheeler(six_wheeler_model):
    _same(*_both(FrictionSolver(six_wheeler_model), _route(six_wheeler_model), 0.0))


def test_batched_mu_required_with_a_speed_profile(bump_model):
    T = _route(bump_model, 200)
    u = np.linspace(0.05, 0.5, len(T))
    udot = 0.4 * np.sin(np.linspace(0, 6, len(T)))
    _same(*_both(FrictionSolver(bump_model), T, u, udot))


def test_batched_mu_required_is_infinite_where_the_per_state_path_is(bump_model):
    """A floor the rover cannot meet at some states, and motors too weak at top speed: the
    infinite states (phase 1 infeasible; b beyond the motors) are the same."""
    T = _route(bump_model, 150)
    for solver, u in ((FrictionSolver(bump_model, N_min=50.0), 0.0),
                      (FrictionSolver(bump_model), 0.5)):
        new, old = _both(solver, T, u)
        assert 0 < np.sum(~np.isfinite(new[0])) < len(T)
        _same(new, old)


def test_a_failed_mapped_call_goes_through_the_per_state_solver(bump_model, monkeypatch):
    T = _route(bump_model, 60)
    solver = FrictionSolver(bump_model, N_min=45.0)  # some states need phase 1
    ref = solver.route(T, 0.0)

    def broken(kind, nw, n):
        def call(**_):
            raise RuntimeError("qpOASES failed")
        return call

    calls = []
    monkeypatch.setattr(friction_batch, "_mapped", broken)
    orig = solver.solve_lp
    monkeypatch.setattr(solver, "solve_lp", lambda kind, args: calls.append(kind)
                        or orig(kind, args))
    again = solver.route(T, 0.0)
    # Phase 1 only where equal torques do not meet the floor (they start the others).
    assert calls.count("phase1") == np.sum(~np.isfinite(ref[1])) > 0 and "step" in calls
    _same(again, ref)


def test_a_barely_loaded_first_iterate_does_not_certify_itself(cedra):
    """On a 0.3266 m step CEDRA's equal torques leave a wheel with almost no load, a ratio of
    ~1e15 at the first iterate: the steps must start from trial λ = 10 instead (at λ = 1e15
    the LP's rows lose f to rounding, and both paths had returned 2e15–5e15 for a need of
    2.331, and the batch's hot starts made it vary run to run), in both paths."""
    from rover_opt.analysis.climb import step_need

    batched = step_need(cedra, 0.3266)[0]
    FrictionSolver.batched = False
    try:
        per_state = step_need(cedra, 0.3266)[0]
    finally:
        FrictionSolver.batched = True
    assert per_state == pytest.approx(2.33099, abs=1e-4)
    assert batched == pytest.approx(per_state, rel=1e-9)
