"""The design NLP's transcription against independent computations of the same things: its
hand-assembled Jacobian and Hessian against CasADi's own differentiation of the whole
graph, and its node rows against the simulator and the verifier."""

import casadi as ca
import numpy as np
import pytest

from rover_opt import RoverModel, load_rover, load_terrain, rover_from_dict
from rover_opt.design.limits import Limits
from rover_opt.design.nlp import DesignProblem, DesignVariable
from rover_opt.design.speed import FreeSpeed
from rover_opt.design.verify import evaluate_design
from tests.common import BUMP, CEDRA, ROOT

BUILT = ROOT / "configs" / "cedra_built.yaml"
SAND = ROOT / "configs" / "sand_bump.yaml"

SPEED = 0.2


def _battery_rover():
    """CEDRA with every battery term on: gearbox friction, half regeneration, housekeeping."""
    d = load_rover(CEDRA).to_dict()
    d["motors"].update(friction_torque=0.05, viscous_friction=0.01)
    d["battery"] = {"regen_efficiency": 0.5, "housekeeping_power": 5.0}
    return rover_from_dict(d)


def _small(profile=None, compiled="auto", battery=False, slope=None):
    m = RoverModel(_battery_rover() if battery else load_rover(CEDRA), load_terrain(BUMP))
    lo, hi = m.kin.route(m.theta0)
    xs = np.linspace(lo, hi, 6)
    names = ("l2", "l5", "l9", "l12", "k", "r")  # r: the continuity rows become nonlinear
    vs = [DesignVariable(n, m.param(n), 0.8 * m.param(n), 1.2 * m.param(n)) for n in names]
    lim = Limits.for_rover(m.rover, spring_min=0.05, spring_max=0.3, max_length=1.1,
                           max_height=0.6, side_slope_deg=slope)
    extras = ("battery_energy", "mass") if battery else ()
    return DesignProblem(m, vs, xs, SPEED, lim, profile, compiled=compiled, extras=extras)


@pytest.fixture(scope="module")
def small():
    """CEDRA over the bump on 6 nodes, six parameters free, every check on."""
    return _small()


def _built(profile=None):
    """The built CEDRA (tubes, spring part, battery) with its stresses imposed: pin-force
    unknowns and stress rows at every node, the battery's energy and the mass as rows."""
    m = RoverModel(load_rover(BUILT), load_terrain(BUMP))
    lo, hi = m.kin.route(m.theta0)
    xs = np.linspace(lo, hi, 6)
    names = ("l2", "l5", "l9", "l13", "l0", "k")
    vs = [DesignVariable(n, m.param(n), 0.8 * m.param(n), 1.2 * m.param(n)) for n in names]
    lim = Limits.for_rover(m.rover, safety_factor=2.0, max_length=1.1)
    return DesignProblem(m, vs, xs, SPEED, lim, profile, extras=("battery_energy", "mass"),
                         stress="all")


def _sand():
    """CEDRA over the sand bump: each wheel's slip and entry angles (and the margin's, at
    ±max_slip) as unknowns at every node, the motors giving the soil's torque, the three soil
    objectives as epigraphs."""
    from rover_opt.design.study.soil import soil_ground

    m = RoverModel(load_rover(CEDRA), load_terrain(SAND))
    lo, hi = m.kin.route(m.theta0)
    xs = np.linspace(lo, hi, 5)
    names = ("l2", "l5", "l9", "k", "r")
    vs = [DesignVariable(n, m.param(n), 0.8 * m.param(n), 1.2 * m.param(n)) for n in names]
    lim = Limits.for_rover(m.rover, max_length=1.1)
    return DesignProblem(m, vs, xs, SPEED, lim, extras=("mass",),
                         soil=soil_ground(m, {"drawbar_margin": 1.0}, 0.0))


@pytest.fixture(scope="module", params=["constant", "free", "battery", "built", "sand", "slope"])
def either(request, small):
    """The same at constant speed, with a free speed profile (u² and d(u²)/ds unknowns
    at every node, u̇ in eq. 54, the motors' limits at u = √b, the time a sum of ρ/√b), and
    with the battery's energy as a sixth objective (friction, regeneration at η = 0.5 and a
    housekeeping power: every smooth kink of its power exercised) on a free profile."""
    if request.param == "constant":
        return small
    free = FreeSpeed(mean=SPEED, time=None, max=0.4, min=0.05, accel=0.3)
    if request.param == "built":
        return _built(free)
    if request.param == "sand":
        return _sand()
    if request.param == "slope":  # the side slope with the suspension free: ΔN per node
        return _small(slope=35.0)
    return _small(free, battery=request.param == "battery")


#: Weights of every objective an NLP carries.
ALL = {"energy": 1.0, "peak_torque": 0.5, "cg_straightness": 2.0, "friction_required": 0.3,
       "traversal_time": 0.4, "battery_energy": 0.6, "mass": 0.2, "sinkage": 30.0, "slip": 1.5,
       "drawbar_margin": 4.0}


def _all(prob):
    return {k: v for k, v in ALL.items() if k in prob.objective_names}


def _points(prob, n=3, seed=0):
    """The starting point and perturbations of it (off the constraint manifold)."""
    rng = np.random.default_rng(seed)
    x0 = prob.x0()
    pts = [x0 * (1 + 1e-2 * rng.standard_normal(x0.size)) for _ in range(n - 1)]
    if prob.layout.free_speed:  # d(u²)/ds starts at 0: move it so that u̇ ≠ 0 is exercised
        L, k = prob.layout, len(prob.xs)
        for x in pts:
            X = x[:-1].reshape(k, L.size)
            X[:, L["du2"]] = 0.05 * rng.standard_normal((k, 1))
    return [x0] + pts


def test_hand_built_jacobian_equals_automatic_differentiation(either):
    small = either
    X, g = small.nlp["x"], small.nlp["g"]
    p = ca.MX.sym("p", len(small.objective_names))
    ad = ca.Function("ad", [X, p], [ca.jacobian(g, X)])
    hand = small.functions["jac_g"]
    w = small.weights_vector({"energy": 1.0})
    for x in _points(small):
        J_hand = np.asarray(ca.DM(hand(x=x, p=w)["jac_g_x"]))
        J_ad = np.asarray(ca.DM(ad(x, w)))
        scale = np.abs(J_ad).max()
        assert J_hand.shape == J_ad.shape
        assert np.abs(J_hand - J_ad).max() <= 1e-9 * scale
        # The constraint values the solver sees are the registry's.
        assert np.allclose(np.asarray(hand(x=x, p=w)["g"]).ravel(),
                           np.asarray(small.functions["g"](x)).ravel(), rtol=0, atol=0)


def test_hand_built_objective_gradient_equals_automatic_differentiation(either):
    """Ipopt gets ∇f from the nodes' own objective gradients; it must be AD's ∇f."""
    small = either
    X, f, p = small.nlp["x"], small.nlp["f"], small.nlp["p"]
    ad = ca.Function("ad", [X, p], [f, ca.gradient(f, X)])
    hand = small.functions["grad_f"]
    w = small.weights_vector(_all(small))
    for x in _points(small):
        fh, gh = (np.asarray(ca.DM(v)).ravel() for v in hand(x, w))
        fa, ga = (np.asarray(ca.DM(v)).ravel() for v in ad(x, w))
        assert fh == pytest.approx(fa, rel=1e-14)
        assert np.abs(gh - ga).max() <= 1e-12 * np.abs(ga).max()


def test_hand_built_hessian_equals_automatic_differentiation(either):
    small = either
    X, g, f, p = small.nlp["x"], small.nlp["g"], small.nlp["f"], small.nlp["p"]
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", g.shape[0])
    lag = lam_f * f + ca.dot(lam_g, g)
    ad = ca.Function("ad", [X, p, lam_f, lam_g], [ca.triu(ca.hessian(lag, X)[0])])
    hand = small.functions["hess_lag"]
    rng = np.random.default_rng(1)
    for k, x in enumerate(_points(small, 2)):
        w = small.weights_vector(_all(small))
        lg = rng.standard_normal(g.shape[0])
        H_hand = np.asarray(ca.DM(hand(x=x, p=w, lam_f=0.7 + k, lam_g=lg)["hess_gamma_x_x"]))
        H_ad = np.asarray(ca.DM(ad(x, w, 0.7 + k, lg)))
        scale = np.abs(H_ad).max()
        assert np.abs(H_hand - H_ad).max() <= 1e-9 * scale


def test_registry_names_and_bounds_every_row(small):
    rows = small.rows
    assert rows.size == len(rows.lbg) == len(rows.ubg) == small.nlp["g"].shape[0]
    assert [b.name for b in rows.blocks] == ["nodes", "consensus", "cg_line", "peak_torque",
                                             "continuity", "objectives"]
    assert rows.blocks[-1].rows.stop == rows.size
    labels = [rows.label(i) for i in range(rows.size)]
    assert labels[0].startswith("closure wheel w2 on ground at x_w2=")
    assert "envelope length w4-w1 at x_w2=" in " ".join(labels)
    assert labels[-5:] == ["energy", "peak_torque", "cg_straightness", "friction_required",
                           "traversal_time"]


def test_nlp_node_rows_equal_the_simulator_and_the_verifier(small):
    """At the initial design (every node assembled and its torques from the traction QP),
    the NLP's rows at its nodes equal what the simulator and the verifier compute there."""
    prob, m = small, small.model
    x0 = prob.x0()
    v = prob.node_values(x0)
    eq, ineq = v["eq"], v["ineq"]
    # Closure, rate and eq. 54 rows vanish: the start is the simulator's solution.
    assert np.abs(eq).max() < 1e-8
    names = prob.nodes.ineq_names
    th = prob.space.theta_init
    T = m.evaluate_route(prob.warm.C, th)
    lim = prob.limits
    for i in range(len(prob.xs)):
        tau = prob.warm.traction[i].tau
        N, f = T.at(i).ground_forces(SPEED, tau)
        for j, w in enumerate(m.rover.wheel_names):
            row = {nm: ineq[k, i] for k, nm in enumerate(names)}
            assert row[f"normal force {w}"] == pytest.approx(N[j] - lim.N_min, abs=1e-8)
            assert row[f"friction {w} (forward)"] == pytest.approx(lim.mu * N[j] - f[j], abs=1e-8)
    # The verifier's geometric margins at the node states, with the NLP's limits.
    _, _, route = evaluate_design(m, th, SPEED, (prob.xs[0], prob.xs[-1]), len(prob.xs), lim,
                                  checks=prob.checks)
    assert np.allclose(route.C, prob.warm.C, atol=1e-10)
    g, _ = prob.checks.evaluate(route.C, th, lim)
    on = prob.checks.enabled(lim)
    first = names.index(prob.checks.rows[on[0]].name)
    assert np.allclose(ineq[first:first + len(on)], g[:, on].T, rtol=0, atol=1e-12)
    assert len(on) == len(names) - first  # every geometric row of the NLP is a check


def test_verifier_without_friction_needed_measures_the_rest_the_same(small):
    """The black-box baseline's fast score: every metric but μ_req (NaN) as in the full one."""
    import dataclasses
    import math

    m, th, xs, lim = small.model, small.space.theta_init, small.xs, small.limits
    full, df, _ = evaluate_design(m, th, SPEED, (xs[0], xs[-1]), len(xs), lim, checks=small.checks)
    fast, df2, _ = evaluate_design(m, th, SPEED, (xs[0], xs[-1]), len(xs), lim,
                                   checks=small.checks, friction_needed=False)
    a, b = dataclasses.asdict(full), dataclasses.asdict(fast)
    assert full.mu_required_optimal > 0 and math.isnan(fast.mu_required_optimal)
    for k in ("mu_required_optimal", "mu_required_equal"):
        a.pop(k), b.pop(k)
    assert a == b and df.equals(df2)


def test_a_warm_start_of_another_layout_starts_from_the_initial_design(small):
    """A sweep store's vector from before the NLP's layout changed cannot start it: the solve
    starts as without one (and says so), rather than crashing or reading the wrong entries."""
    import logging

    a = small.solve({"energy": 1.0}, tol=1e-4, max_iter=3)
    records: list[logging.LogRecord] = []
    h = logging.Handler()
    h.emit = records.append  # the CLI's logging setup (other tests) stops propagation: caplog
    lg = logging.getLogger("rover_opt")  # would see nothing after it
    level = lg.level
    lg.addHandler(h)
    lg.setLevel(logging.INFO)
    try:
        b = small.solve({"energy": 1.0}, tol=1e-4, max_iter=3, x0=np.ones(small.n_variables + 2400))
    finally:
        lg.removeHandler(h)
        lg.setLevel(level)
    assert np.array_equal(a.x, b.x)
    assert any("does not fit this NLP" in r.getMessage() for r in records)


def test_compiled_must_be_a_bool_or_auto():
    for bad in (1, 0, 1.0, "yes", None):
        with pytest.raises(ValueError, match="compiled must be True, False or 'auto'"):
            _small(compiled=bad)


def test_solution_parser_returns_typed_pieces(small):
    x0 = small.x0()
    sol = small.parse(x0)
    m = small.model
    assert sol.C.shape == (len(small.xs), m.nc) and np.allclose(sol.C, small.warm.C)
    assert np.allclose(sol.C[:, m.kin.ref], small.xs)
    assert sol.tau.shape == (len(small.xs), m.nw)
    assert np.allclose(sol.tau, [r.tau for r in small.warm.traction])
    assert np.allclose(sol.theta, small.space.theta_init)
    assert sol.consensus_gap == 0.0
    assert sol.T_peak == pytest.approx(np.abs(sol.tau_phys).max())


def test_envelope_length_does_not_depend_on_wheel_order(cedra, tmp_path):
    """Listed front to rear, the rover has the same envelope (the old check always passed)."""
    from rover_opt.design.checks import GeometricChecks, reference_pose
    from rover_opt.rover.rover_file import rover_from_dict

    d = cedra.to_dict()
    d["wheels"] = list(reversed(d["wheels"]))
    flipped = rover_from_dict(d)
    lims = Limits.for_rover(cedra, max_length=0.8)  # shorter than the rover: must fail
    out = []
    for rover in (cedra, flipped):
        m = RoverModel(rover, load_terrain(BUMP))
        c = m.kin.assemble(-1.0, m.theta0, m.kin.guess(-1.0))
        ch = GeometricChecks(m, reference_pose(m, c, m.theta0))
        assert (ch.pose.rear, ch.pose.front) == ("w1", "w4")
        _, meas = ch.evaluate(c[None, :], m.theta0, lims)
        row = next(i for i, rw in enumerate(ch.rows) if rw.kind == "max_length")
        out.append(meas[0, row])
        assert [v for v in ch.violations(np.array([-1.0]), meas, lims) if "envelope" in v] == [
            "x_ref=-1.000 m: envelope length w4-w1 0.9497 m > 0.8 m"]
    assert out[0] == pytest.approx(out[1], rel=1e-12)
    assert out[0] == pytest.approx(0.95, abs=2e-3)  # W1 (0, .1) to W4 (.75, .1), + 2r


def test_verifier_measures_the_true_envelope_whatever_the_rows_pair(cedra):
    """The NLP's length row is measured between the reference pose's extreme wheels; the
    verifier measures the rover's true length and reports it when another pair is further
    apart than the limit (here a pose that wrongly names w2 as the rearmost wheel)."""
    from rover_opt.design.checks import GeometricChecks, ReferencePose, reference_pose

    m = RoverModel(cedra, load_terrain(BUMP))
    c = m.kin.assemble(-1.0, m.theta0, m.kin.guess(-1.0))[None, :]
    xs = np.array([-1.0])
    branch = reference_pose(m, c[0], m.theta0).branch
    right = GeometricChecks(m, ReferencePose(branch, "w1", "w4"))
    wrong = GeometricChecks(m, ReferencePose(branch, "w2", "w4"))
    length, rear, front = right.envelope_extent(c, m.theta0)
    assert length[0] == pytest.approx(0.95, abs=2e-3) and (rear, front) == (["w1"], ["w4"])
    lim = Limits.for_rover(cedra, max_length=0.9)
    assert right.envelope_violations(xs, right.envelope_extent(c, m.theta0), lim) == []
    _, meas = right.evaluate(c, m.theta0, lim)
    assert [v for v in right.violations(xs, meas, lim) if "envelope" in v] == [
        "x_ref=-1.000 m: envelope length w4-w1 0.9497 m > 0.9 m"]
    _, meas = wrong.evaluate(c, m.theta0, lim)
    # w4-w2 is 0.75 m: the row passes…
    assert [v for v in wrong.violations(xs, meas, lim) if "envelope" in v] == []
    msg = wrong.envelope_violations(xs, wrong.envelope_extent(c, m.theta0), lim)  # …not so
    assert msg == ["x_ref=-1.000 m: envelope length w4-w1 0.9497 m > 0.9 m (the wheels furthest "
                   "out are not those of the reference pose)"]


def test_progress_monitors_survive_solvers_built_later(small):
    """Each cached Ipopt solver keeps its own iteration callback: a solve with other options
    must not disable the first solver's progress reports."""
    seen = {"a": 0, "b": 0}

    def count(k):
        return lambda it, f, viol: seen.__setitem__(k, seen[k] + 1)

    small.solve({"energy": 1.0}, tol=1e-4, max_iter=3, monitor=count("a"))
    small.solve({"energy": 1.0}, tol=1e-5, max_iter=3, monitor=count("b"))
    n_a = seen["a"]
    small.solve({"energy": 1.0}, tol=1e-4, max_iter=3, monitor=count("a"))
    assert n_a >= 3 and seen["b"] >= 3 and seen["a"] == 2 * n_a


def test_an_old_ctrl_c_does_not_stop_a_later_library_solve(small):
    """In a notebook, a Ctrl-C that interrupted one solve must not stop the next one."""
    import signal

    from rover_opt.core import util

    # A notebook's Ctrl-C raises KeyboardInterrupt (the tests may run where it is ignored).
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        util._INTERRUPTED.set()  # as left by an interrupted earlier call
        res = small.solve({"energy": 1.0}, tol=1e-4, max_iter=2)
    finally:
        signal.signal(signal.SIGINT, old)
    assert res.stats["iterations"] == 2 and not util.interrupted()
