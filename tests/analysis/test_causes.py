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
