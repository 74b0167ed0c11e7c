"""The design NLP's two ways of carrying the ground forces at a node (docs/model.md §8.8):
λ, the closure's multipliers (nc−1 unknowns, the default), against the virtual-normal rates
Gn (the original (nc−1)·nw unknowns). The first rests on the virtual-normal rows being linear
in their rates with one coefficient row R for every wheel; that is checked on the model's own
Kane rows, then the two transcriptions are compared at the same states and at their optima."""

import numpy as np
import pytest

from rover_opt import RoverModel, load_rover, load_terrain
from rover_opt.design.limits import Limits
from rover_opt.design.nlp import transcription as P
from rover_opt.design.nlp.node import build_node
from rover_opt.design.study import load_study, prepare
from tests.common import BUMP, CEDRA, ROOT

SPEED = 0.2
ROVERS = [CEDRA, ROOT / "configs" / "rocker_bogie.yaml", ROOT / "configs" / "six_wheeler.yaml"]


@pytest.mark.parametrize("path", ROVERS, ids=lambda p: p.stem)
def test_virtual_normal_rows_are_linear_in_their_rates_with_one_row_for_all_wheels(path):
    m = RoverModel(load_rover(path), load_terrain(BUMP))
    nc, nw = m.nc, m.nw
    rng = np.random.default_rng(1)
    c = m.kin.march(np.array([m.kin.route(m.theta0)[0] + 0.3]), m.theta0)[0]
    G, H = rng.standard_normal(nc), rng.standard_normal(nc)

    def rows(Gn):
        r = {k: np.asarray(v) for k, v in
             m.kane_rows(c=c, G=G, H=H, Gn=Gn, theta=m.theta0).items()}
        tau = np.linspace(1.0, 2.0, nw)
        return (r["Mr"].ravel() * 0.3 + r["Nr"].ravel() * SPEED**2 + 9.81 * r["Wr"].ravel()
                + r["kKr"].ravel() - r["Er"] @ tau)

    base = rows(np.zeros((nc, nw)))
    R = np.zeros((nw, nc))
    for j in range(nw):
        for k in range(nc):
            Gn = np.zeros((nc, nw))
            Gn[k, j] = 1.0
            R[j, k] = rows(Gn)[1 + j] - base[1 + j]
    scale = np.abs(R).max()
    assert scale > 1.0  # the rows do depend on the rates
    np.testing.assert_allclose(R, np.repeat(R[:1], nw, axis=0), rtol=0, atol=1e-12 * scale)
    Gn = rng.standard_normal((nc, nw))  # and superpose: Q_nj − Q_nj(0) = R·Gn_j
    np.testing.assert_allclose(rows(Gn)[1:1 + nw] - base[1:1 + nw], R[0] @ Gn,
                               rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(rows(Gn)[1 + nw:], base[1 + nw:], rtol=0, atol=1e-12 * scale)


def _problem(formulation):
    """The shipped energy study at its quick settings (30 nodes, 16 parameters free)."""
    study, rover, terrain = load_study(ROOT / "studies" / "cedra_energy.yaml", quick=True)
    old = P.FORMULATION
    P.FORMULATION = formulation
    try:
        return prepare(study, rover, terrain).problem, study
    finally:
        P.FORMULATION = old


@pytest.fixture(scope="module")
def pair():
    return _problem("multipliers"), _problem("rates")


def test_the_two_transcriptions_give_the_same_rows_at_the_start(pair):
    (lam, _), (rates, _) = pair
    assert lam.layout.size < rates.layout.size
    vl, vr = lam.node_values(lam.x0()), rates.node_values(rates.x0())
    # Every equality holds at the simulator's states (λ and Gn solved exactly).
    assert np.abs(vl["eq"]).max() < 1e-9 and np.abs(vr["eq"]).max() < 1e-9
    # Normal forces, friction, motors and the checks: the same numbers.
    assert lam.nodes.ineq_names == rates.nodes.ineq_names
    scale = np.abs(vr["ineq"]).max()
    np.testing.assert_allclose(vl["ineq"], vr["ineq"], rtol=0, atol=1e-10 * scale)


def test_the_two_transcriptions_agree_with_a_free_speed_profile():
    """With u̇ ≠ 0 (a free profile's d(u²)/ds moved off zero) the inertia term enters R:
    the contact rows of both transcriptions, each with its own ground unknowns solved at
    the state, still agree."""
    from .test_transcription import FreeSpeed, _small

    rows = {}
    for form in ("multipliers", "rates"):
        old, P.FORMULATION = P.FORMULATION, form
        try:
            prob = _small(FreeSpeed(mean=SPEED, time=None, max=0.4, min=0.05, accel=0.3))
        finally:
            P.FORMULATION = old
        L, n = prob.layout, len(prob.xs)
        X = prob.x0()[:-1].reshape(n, L.size).copy()
        X[:, L["du2"].start] = np.linspace(-0.2, 0.3, n)  # u̇ = ½·du2·g_s ≠ 0
        X[:, L["u2"].start] = np.linspace(0.03, 0.09, n)
        # Re-solve this formulation's ground unknowns at the new motion (λ or Gn).
        if form == "multipliers":
            sx = np.asarray(prob.xs)[None, :]
            X[:, L["lam"]] = np.asarray(prob.nodes.multipliers.map(n)(
                cp=X[:, L["cp"]].T, Gp=X[:, L["Gp"]].T, Hp=X[:, L["Hp"]].T, tau=X[:, L["tau"]].T,
                u2=X[:, L["u2"]].T, du2=X[:, L["du2"]].T, s=sx,
                theta=prob.space.theta_init)["lam"]).T
        x = np.append(X.ravel(), 0.0)
        v = prob.node_values(x)
        assert np.abs(v["eq"][:-1]).max() < 1e-9  # every row but eq. 54 (the torques are old)
        rows[form] = v["ineq"]
    nf = 3 * prob.model.nw  # the normal-force and friction rows come first
    a, b = rows["multipliers"], rows["rates"]
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * np.abs(b).max())
    assert np.abs(a[:nf]).max() > 1.0


def test_the_two_transcriptions_reach_the_same_optimum(pair):
    (lam, study), (rates, _) = pair
    a = lam.solve(study.weights, tol=1e-9, max_iter=study.max_iter)
    b = rates.solve(study.weights, tol=1e-9, max_iter=study.max_iter)
    assert a.success and b.success, (a.status, b.status)
    assert a.objectives["energy"] == pytest.approx(b.objectives["energy"], rel=1e-6)
    for v in lam.free:
        assert a.design[v.name] == pytest.approx(b.design[v.name], rel=1e-5, abs=1e-7)
    # And the multipliers' problem is the smaller one.
    assert a.stats["n_variables"] < b.stats["n_variables"]


def test_unknown_formulation_is_refused(bump_model):
    lim = Limits.for_rover(bump_model.rover)
    with pytest.raises(ValueError, match="unknown formulation 'lagrange'; allowed: "
                                         "multipliers, rates"):
        build_node(bump_model, lim, SPEED, None, None, "lagrange")
