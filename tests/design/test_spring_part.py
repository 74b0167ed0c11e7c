"""A real spring part's limits (largest extension, compression and force; docs/model.md §8.3):
the measures by hand, the same rows at the NLP's nodes and in the re-run, and a design NLP
that keeps them."""

import numpy as np
import pytest

from rover_opt import RoverModel, load_rover, load_terrain, rover_from_dict
from rover_opt.core.errors import ConfigError
from rover_opt.design.checks import GeometricChecks, reference_pose
from rover_opt.design.limits import Limits
from rover_opt.design.nlp import DesignProblem, DesignVariable
from rover_opt.design.verify import evaluate_design
from tests.common import BUMP, CEDRA

SPEED = 0.2


def _rover(part, initial_tension=0.0):
    d = load_rover(CEDRA).to_dict()
    d["springs"][0]["part"] = part
    d["springs"][0]["initial_tension"] = initial_tension
    return rover_from_dict(d, "parted.yaml")


def test_part_rows_measure_the_excess_over_the_part_by_hand():
    R = _rover({"max_extension": 0.02, "max_compression": "0.4*l0", "max_force": 30.0},
               initial_tension=2.0)
    m = RoverModel(R, load_terrain(BUMP))
    lo, _ = m.kin.route(m.theta0)
    c = m.kin.assemble(lo + 0.5, m.theta0)
    chk = GeometricChecks(m, reference_pose(m, c, m.theta0))
    names = [r.name for r in chk.rows]
    _, meas = chk.evaluate(c[None, :], m.theta0, Limits.for_rover(R))
    got = dict(zip(names, meas[0], strict=True))
    P = m.kin.positions(c, m.theta0)
    L = float(np.linalg.norm(P["S_a"] - P["S_b"]))
    k, l0 = m.param("k"), m.param("l0")
    T = 2.0 + k * (L - l0)
    assert got["spring front extension"] == pytest.approx((L - l0) - 0.02, abs=1e-12)
    assert got["spring front compression"] == pytest.approx((l0 - L) - 0.4 * l0, abs=1e-12)
    assert got["spring front force (pull)"] == pytest.approx(T - 30.0, abs=1e-9)
    assert got["spring front force (push)"] == pytest.approx(-T - 30.0, abs=1e-9)
    # Only the limits a part gives make rows.
    m2 = RoverModel(_rover({"max_force": 30.0}), load_terrain(BUMP))
    chk2 = GeometricChecks(m2, reference_pose(m2, c, m2.theta0))
    assert [r.name for r in chk2.rows if r.kind == "spring_part"] == [
        "spring front force (pull)", "spring front force (push)"]


def test_the_verifier_reports_a_part_that_is_too_short():
    """The reference CEDRA squeezes its spring from 0.18 m to 0.082 m over the bump: a part
    that takes 40 % of its free length is overrun, one that takes 60 % is not."""
    out = {}
    for share in (0.4, 0.6):
        R = _rover({"max_compression": f"{share}*l0", "max_extension": 0.06})
        m = RoverModel(R, load_terrain(BUMP))
        span = m.kin.route(m.theta0)
        met, df, _ = evaluate_design(m, m.theta0, SPEED, span, 400, Limits.for_rover(R),
                                     friction_needed=False)
        out[share] = met, df
    bad, df = out[0.4]
    assert not bad.feasible
    assert any("spring front compression exceeds the spring part's limit" in v
               for v in bad.violations)
    excess = df["spring_front_compression_excess"].max()
    assert excess == pytest.approx(0.18 - 0.0817 - 0.072, abs=2e-3)
    ok = out[0.6][0]
    assert ok.feasible, ok.violations
    # Switched off, the part is not imposed.
    R = _rover({"max_compression": "0.4*l0"})
    m = RoverModel(R, load_terrain(BUMP))
    met, _, _ = evaluate_design(m, m.theta0, SPEED, m.kin.route(m.theta0), 200,
                                Limits.for_rover(R, spring_part=None), friction_needed=False)
    assert met.feasible


def test_nlp_keeps_the_part_and_its_rows_equal_the_reruns():
    """A small energy NLP with a part too short for the reference design: its optimum keeps
    the compression within the part at the nodes (backed off) and in the fine re-run."""
    R = _rover({"max_compression": "0.4*l0", "max_extension": 0.06})
    m = RoverModel(R, load_terrain(BUMP))
    lo, hi = m.kin.route(m.theta0)
    xs = np.linspace(lo, hi, 24)
    names = ("l12", "l13", "l14", "k")
    vs = [DesignVariable(n, m.param(n), 0.7 * m.param(n), 1.3 * m.param(n)) for n in names]
    lim = Limits.for_rover(R)
    prob = DesignProblem(m, vs, xs, SPEED, lim.tightened(0.05, 30.0))
    x0 = prob.x0()
    # At the start, the node rows are the checks' own function at the node states.
    v = prob.node_values(x0)
    rows = {nm: v["ineq"][i] for i, nm in enumerate(prob.nodes.ineq_names)}
    g, _ = prob.checks.evaluate(prob.warm.C, prob.space.theta_init, prob.limits)
    i = [r.name for r in prob.checks.rows].index("spring front compression")
    assert np.allclose(rows["spring front compression"], g[:, i], atol=1e-12, rtol=0)
    assert rows["spring front compression"].min() < 0  # the reference design overruns it
    res = prob.solve({"energy": 1.0}, tol=1e-6, max_iter=300)
    assert res.success, res.status
    met, df, _ = evaluate_design(m, res.theta, SPEED, (lo, hi), 480, lim, checks=prob.checks,
                                 c0=res.solution.C[0], friction_needed=False)
    assert df["spring_front_compression_excess"].max() <= 1e-6
    assert not [x for x in met.violations if "spring" in x]


@pytest.mark.parametrize("part, match", [
    ({"max_extension": -0.01}, r"springs\[0\]\.part\.max_extension: must be >= 0"),
    ({"max_force": 0}, r"springs\[0\]\.part\.max_force.*must be > 0"),
    ({"max_force": "nope"}, r"springs\[0\]\.part\.max_force.*unknown parameter 'nope'"),
    ({"stroke": 0.1}, r"springs\[0\]\.part\.stroke: unknown key"),
    ({"max_compression": float("nan")}, r"springs\[0\]\.part\.max_compression"),
])
def test_bad_parts_are_refused_with_their_key(part, match):
    with pytest.raises(ConfigError, match=match):
        _rover(part)


def test_initial_tension_must_not_be_negative():
    with pytest.raises(ConfigError, match=r"springs\[0\]\.initial_tension: must be >= 0"):
        _rover({}, initial_tension=-1.0)
