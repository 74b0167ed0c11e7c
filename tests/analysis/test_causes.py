"""Answers that name their cause (analysis.causes): where μ_req is infinite, the limit named
is the one that, relaxed by the amount reported, lets μ_req (computed by the Dinkelbach LPs,
another path) become finite; stretches group states; kink doubts bound what a skipped kink
state may change."""

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from rover_opt.analysis.causes import Binding, kink_doubts, route_causes, stretches
from rover_opt.analysis.crossing import SkippedKink
from rover_opt.analysis.friction import FrictionProfile, FrictionSolver
from tests.common import CEDRA


@pytest.fixture(scope="module")
def bump_terms(bump_model):
    th = bump_model.theta0
    xs = np.linspace(*bump_model.kin.route(th), 120)
    return bump_model.evaluate_route(bump_model.kin.march(xs, th), th)


def _solver(model, stall=None, N_min=None):
    s = FrictionSolver(model, N_min=N_min)
    if stall is not None:
        s.motors = dataclasses.replace(s.motors, stall_torque=stall)
    return s


def _causes(model, solver, T):
    opt, eq, _, _ = solver.route(T, 0.0)
    z = np.zeros(len(T))
    return opt, eq, route_causes(solver, T, z, z, opt, eq, model.rover.wheel_names)


def test_weak_motors_are_named_and_their_shortfall_is_what_the_drive_needs(bump_model,
                                                                           bump_terms):
    """0.5 N·m motors: wherever μ_req is infinite the drive is short by a factor a > 1, and
    motors a·(1 + 1e-3) stronger give a finite μ_req there (a·(1 − 1e-3): still infinite)."""
    solver = _solver(bump_model, stall=0.5)
    opt, eq, why = _causes(bump_model, solver, bump_terms)
    bad = np.flatnonzero(~np.isfinite(opt))
    assert 10 < len(bad) < len(opt)
    assert all(c == (Binding("all", "drive", c[0].amount),) for c in
               (why["optimal"][i] for i in bad))
    a = max(why["optimal"][i][0].amount for i in bad)
    assert a > 1.5
    worst = max(bad, key=lambda i: why["optimal"][i][0].amount)
    for factor, finite in ((1 + 1e-3, True), (1 - 1e-3, False)):
        mu = _solver(bump_model, stall=0.5 * a * factor).at(bump_terms.at(int(worst))).optimal
        assert math.isfinite(mu) is finite
    # Equal torques: each wheel's motor past its limit; raised by the largest excess (per
    # motor of the wheel) they are within it.
    assert all(all(b.kind == "motor-equal" for b in why["equal"][i]) for i in bad)
    n = bump_model.counts
    excess = max(b.amount / n[bump_model.rover.wheel_names.index(b.wheel)]
                 for i in bad for b in why["equal"][i])
    s = _solver(bump_model, stall=0.5 + excess * (1 + 1e-6))
    assert np.all(np.isfinite(s.route(bump_terms, 0.0)[1][bad]))


def test_a_floor_the_motors_cannot_meet_is_named_with_its_shortfall(bump_model, bump_terms):
    """N_min = 50 N: where μ_req is infinite the floor binds; where the motors stand in the
    way, lowering the floor by the reported shortfall lets the LPs find torques, and motors
    1000× stronger do too; where it binds whatever the torques, they do not."""
    solver = _solver(bump_model, N_min=50.0)
    opt, _, why = _causes(bump_model, solver, bump_terms)
    bad = np.flatnonzero(~np.isfinite(opt))
    assert len(bad)
    kinds = {b.kind for i in bad for b in why["optimal"][i]}
    assert kinds <= {"motor-floor", "floor-always", "lift-off-always"} and kinds
    strong = _solver(bump_model, stall=6000.0, N_min=50.0).route(bump_terms, 0.0)[0]
    for i in bad:
        c = why["optimal"][i]
        if c[0].kind == "motor-floor":
            short = max(b.amount for b in c)
            lower = _solver(bump_model, N_min=50.0 - short * (1 + 1e-6) - 1e-6)
            assert math.isfinite(lower.at(bump_terms.at(int(i))).optimal)
            assert math.isfinite(strong[i])
        else:
            assert not math.isfinite(strong[i])


def test_stretches_group_consecutive_states_by_the_kinds_that_bind():
    B = Binding
    per = [(), (B("w1", "motor-equal", 1.0),), (B("w2", "motor-equal", 3.0),), (),
           (B("w4", "lift-off-always", 2.0),), (B("w4", "lift-off-always", 5.0),
                                                B("w1", "motor-equal", 0.5))]
    st = stretches(np.arange(6) * 0.1, per)
    assert [(s.start, s.end, s.states) for s in st] == [(0.1, 0.2, 2), (0.4, 0.4, 1),
                                                          (0.5, 0.5, 1)]
    assert st[0].causes == ("w1, w2 motor past its torque limit with equal torques "
                            "(by up to 3 N·m)",)
    assert "w4 lifts off whatever the torques (short by up to 2 N)" in st[1].causes


def _profile(values, skipped):
    n = len(values)
    C = np.arange(n, dtype=float)[:, None] * np.ones((1, 3))
    v = np.asarray(values, float)
    sk = tuple(SkippedKink(lbl, C[a], C[f]) for lbl, a, f in skipped)
    return FrictionProfile(np.arange(n) * 0.01, v, v * 2, C, ("sample",) * n, 0.0,
                           skipped=sk)


def test_a_skipped_kink_state_beside_the_maximum_may_lower_it_by_one_spacing_change():
    # Samples 3 (nearest, before the kink) and 2: μ_req rises 0.3 → 0.5 towards it.
    d = {k.mode: k for k in kink_doubts(_profile([0.1, 0.2, 0.3, 0.5, 0.2], [("w3 before kink 1",
                                                                              3, 2)]))}
    assert d["optimal"].near == 0.5 and d["optimal"].spread == pytest.approx(0.2)
    assert d["optimal"].low_by == pytest.approx(0.2)  # the maximum is that sample
    # Far from the maximum the maximum holds.
    d = {k.mode: k for k in kink_doubts(_profile([0.9, 0.2, 0.3, 0.31, 0.2],
                                                 [("w3 before kink 1", 3, 2)]))}
    assert d["optimal"].low_by == 0 and d["optimal"].bound == pytest.approx(0.32)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "rover_opt.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def floor_rover(tmp_path_factory):
    p = tmp_path_factory.mktemp("causes") / "floor.yaml"
    p.write_text(CEDRA.read_text().replace("N_min: 0.0", "N_min: 45.0"))
    return p


def test_traverse_names_where_no_torques_cross_and_why(floor_rover):
    r = _cli("traverse", floor_rover, "--quiet", "--step", "0.01")
    assert r.returncode == 1, r.stderr
    assert "no optimal torques meet the limits on" in r.stdout
    assert "below the normal-force floor N_min" in r.stdout
    last = r.stderr.strip().splitlines()[-1]
    assert "no torques meet the limits" in last and "x_w2 = " in last and "N_min" in last
    j = json.loads(_cli("traverse", floor_rover, "--quiet", "--step", "0.01", "--json").stdout)
    st = j["infeasible"]["optimal"]
    assert st and all(s["from_m"] <= s["to_m"] and s["causes"] for s in st)


def test_simulate_lists_every_infeasible_stretch(floor_rover, tmp_path):
    r = _cli("simulate", floor_rover, "--out", tmp_path / "sim", "--quiet")
    assert r.returncode == 1, r.stderr
    s = json.loads((tmp_path / "sim" / "summary.json").read_text())
    for tag in ("qp", "equal"):
        assert sum(st["states"] for st in s[f"{tag}_infeasible"]) == \
            s[f"{tag}_infeasible_states"] > 20  # every state, not the first 20
        assert all(st["causes"] for st in s[f"{tag}_infeasible"])


def test_climb_says_what_stops_it_at_the_lowest_step_not_crossed():
    r = _cli("climb", CEDRA, "--quiet", "--json", "--tol", "0.01")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for mode in ("optimal", "equal"):
        why = d[mode]["why_not"]
        assert why.startswith("friction: μ_req ")
        assert float(why.split()[2]) > d["mu"]  # the need at the height not crossed


def test_inspect_gives_each_wheels_forces_and_the_friction_needed():
    r = _cli("inspect", CEDRA, "--x-ref", "0.0", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    c = d["contact"]
    tau = np.array(d["traction"]["tau_qp"])
    N = np.array(c["N_x"]) + np.array(c["N_tau"]) @ tau
    f = np.array(c["f_x"]) + np.array(c["f_tau"]) @ tau
    w = d["wheels"]
    names = list(w)
    np.testing.assert_allclose([w[k]["N_qp"] for k in names], N, rtol=1e-9)
    np.testing.assert_allclose([w[k]["f_qp"] for k in names], f, rtol=1e-9, atol=1e-9)
    mu = d["mu_required"]
    # The least friction any torques need is no more than what the QP's or equal torques use.
    assert 0 < mu["optimal"] <= np.max(np.abs(f) / N) + 1e-12
    assert mu["optimal"] <= mu["equal"] <= max(abs(w[k]["f_equal"]) / w[k]["N_equal"]
                                               for k in names) + 1e-12


class _TwoWheels:
    """The μ_req solver's interface for synthetic two-wheel LPs (counts 1, HiGHS)."""

    nw, N_min = 2, 0.0
    n = np.ones(2)
    motors = None

    def __init__(self, N_min=0.0):
        self.N_min = N_min

    def solve_lp(self, kind, args):
        import casadi as ca

        shape = {"phase1": (3, 6), "step": (7, 3)}[kind]
        lp = ca.conic(f"t_{kind}", "highs", {"a": ca.Sparsity.dense(*shape)},
                      {"highs": {"output_flag": False}})
        return np.asarray(lp(**args)["x"]).ravel()


def _synthetic(N_min, b, N0, Nt, f0=(0.0, 0.0), lim=(5.0, 5.0)):
    from rover_opt.analysis.causes import _optimal_causes

    one = lambda v: np.asarray(v, float)[None]  # noqa: E731
    return _optimal_causes(_TwoWheels(N_min), one([b]).ravel(), one([1.0, 1.0]), one(lim),
                           one(N0), one(f0), one(Nt), one(np.zeros((2, 2))), ("w1", "w2"))[0]


def test_each_kind_of_binding_limit_on_two_wheels_by_hand():
    """Two wheels, E = [1, 1]: loads N = N0 + Nt·τ, motors |τ| ≤ 5 N·m."""
    # No torque moves w1's load, which is −10 N: it lifts off whatever the torques.
    assert _synthetic(0.0, 0.0, [-10, 50], [[0, 0], [0, 0]]) == (
        Binding("w1", "lift-off-always", pytest.approx(10.0)),)
    # Each N·m of τ1 adds 1 N to w1: 10 N·m would lift it to 0, the motors give 5, and τ2 = −τ1
    # (E·τ = 0) keeps w2 within its motor: short by 5 N within them.
    (c,) = _synthetic(0.0, 0.0, [-10, 50], [[1, 0], [0, 0]])
    assert (c.wheel, c.kind) == ("w1", "motor-lift") and c.amount == pytest.approx(5.0)
    # The same with a floor of 20 N that only unlimited motors reach.
    (c,) = _synthetic(20.0, 0.0, [-10, 50], [[1, 0], [0, 0]])
    assert (c.wheel, c.kind) == ("w1", "motor-floor") and c.amount == pytest.approx(25.0)
    # A floor no torque reaches though N ≥ 0 is met.
    (c,) = _synthetic(20.0, 0.0, [10, 50], [[0, 0], [0, 0]])
    assert (c.wheel, c.kind) == ("w1", "floor-always") and c.amount == pytest.approx(10.0)
    # The drive: b = 12 N against 2 × 5 N·m (E = 1).
    (c,) = _synthetic(0.0, 12.0, [10, 50], [[0, 0], [0, 0]])
    assert (c.kind, c.amount) == ("drive", pytest.approx(1.2))
    # Every limit met, but w1 carries no load while it must pull 5 N.
    (c,) = _synthetic(0.0, 0.0, [0, 50], [[0, 0], [0, 0]], f0=(5.0, 0.0))
    assert (c.wheel, c.kind) == ("w1", "unloaded")
    # Terms that are not finite (a dead point).
    assert _synthetic(0.0, float("nan"), [10, 50], [[0, 0], [0, 0]])[0].kind == "singular"


def test_simulate_names_a_saturated_motor_and_a_floor_in_their_units(tmp_path):
    """A hostile trial: 0.5 N·m motors read "motor (up to 69.6 N·m)" (the drive missing, in
    N), and a loaded wheel under N_min read "lift-off"."""
    weak = tmp_path / "weak.yaml"
    weak.write_text(CEDRA.read_text().replace("stall_torque: 6.0", "stall_torque: 0.5"))
    r = _cli("simulate", weak, "--out", tmp_path / "w", "--quiet")
    assert r.returncode == 1
    s = json.loads((tmp_path / "w" / "summary.json").read_text())
    causes = [c for st in s["qp_infeasible"] for c in st["causes"]]
    assert causes and all("motor at its limit, drive short (up to" in c and c.endswith(" N)")
                          for c in causes)
    last = r.stderr.strip().splitlines()[-1]
    assert "the traction QP is infeasible on" in last and "drive short" in last
    floor = tmp_path / "floor.yaml"
    floor.write_text(CEDRA.read_text().replace("N_min: 0.0", "N_min: 45.0"))
    _cli("simulate", floor, "--out", tmp_path / "f", "--quiet")
    s = json.loads((tmp_path / "f" / "summary.json").read_text())
    assert any("w4 below N_min" in c for st in s["qp_infeasible"] for c in st["causes"])


def test_no_torques_are_reported_where_none_meet_the_limits(floor_rover, tmp_path):
    import pandas as pd

    r = _cli("traverse", floor_rover, "--quiet", "--step", "0.01", "--out", tmp_path / "t")
    assert r.returncode == 1
    t = pd.read_csv(tmp_path / "t" / "mu_required.csv")
    inf = ~np.isfinite(t["mu_required_optimal"].astype(float))
    assert inf.any() and t.loc[inf, "tau_optimal_w1"].isna().all()
    assert t.loc[~inf, "tau_optimal_w1"].notna().all()
    d = json.loads(_cli("inspect", floor_rover, "--x-ref", "-0.2", "--json").stdout)
    assert d["mu_required"]["optimal"] == "inf" and d["mu_required"]["tau_optimal"] is None
