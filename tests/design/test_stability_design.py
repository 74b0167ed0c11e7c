"""The side-slope constraint (docs/model.md §19) in the geometric checks the NLP and the
re-run share: its symbolic rows against the numeric support polygon, their derivatives
against finite differences, a study where it binds, and what a study may not ask."""

import json
import math

import casadi as ca
import numpy as np
import pytest
import yaml

from rover_opt import RoverModel, load_rover, load_terrain
from rover_opt.cli import main
from rover_opt.core.errors import ConfigError
from rover_opt.design.checks import GeometricChecks, reference_pose
from rover_opt.design.limits import Limits
from rover_opt.design.study import load_study
from rover_opt.rover.stability import support
from rover_opt.rover.stability_route import route_tipover
from tests.common import BUMP, CEDRA, ROOT

SIDE = ROOT / "studies" / "cedra_side_slope.yaml"


@pytest.fixture(scope="module")
def route():
    m = RoverModel(load_rover(CEDRA), load_terrain(BUMP))
    xs = np.linspace(-1.0, 0.6, 33)
    C = m.kin.march(xs, m.theta0)
    return m, GeometricChecks(m, reference_pose(m, C[0], m.theta0)), C


def test_the_rows_measure_the_support_polygons_side_tipover_angle(route):
    """Symbolic (the checks' CasADi function) equals numeric (the support polygon of
    rover.stability): at every state the least side-slope row is the side tip-over angle."""
    m, ch, C = route
    rows = [i for i, r in enumerate(ch.rows) if r.kind == "side_slope_locked_deg"]
    # CEDRA's hull: w1, the pairs w2 and w3, w4; three edges on each side.
    assert len(rows) == 6
    lim = Limits.for_rover(m.rover, side_slope_locked_deg=40.0)
    _, meas = ch.evaluate(C, m.theta0, lim)
    tip = route_tipover(m, C, m.theta0)
    assert np.allclose(meas[:, rows].min(axis=1), tip["side_slope_locked"], rtol=0, atol=1e-9)
    # The row A·cos α0 + B·sin α0 has the sign of (measure − α0).
    g, _ = ch.evaluate(C, m.theta0, lim)
    assert np.array_equal(g[:, rows] >= 0, meas[:, rows] >= 40.0)


def test_the_rows_derivatives_against_finite_differences(route):
    m, ch, C = route
    rows = [i for i, r in enumerate(ch.rows) if r.kind == "side_slope_locked_deg"]
    c, th, lim = ca.SX.sym("c", m.nc), ca.SX.sym("t", len(m.theta0)), ca.SX.sym("l",
                                                                               len(ch.rows))
    g = ch.function(c=c, theta=th, limit=lim)["g"][rows]
    J = ca.Function("J", [c, th, lim], [g, ca.jacobian(g, ca.vertcat(c, th))])
    limits = np.full(len(ch.rows), 0.0)
    limits[rows] = 45.0
    x0 = np.concatenate([C[10], m.theta0])
    g0, J0 = (np.asarray(v) for v in J(C[10], m.theta0, limits))
    h = 1e-6
    for k in range(len(x0)):
        e = np.zeros(len(x0))
        e[k] = h
        gp = np.asarray(J(*np.split(x0 + e, [m.nc]), limits)[0]).ravel()
        gm = np.asarray(J(*np.split(x0 - e, [m.nc]), limits)[0]).ravel()
        assert np.allclose((gp - gm) / (2 * h), J0[:, k], rtol=1e-5, atol=1e-8)


def test_a_rover_without_a_track_has_no_side_slope_rows():
    d = yaml.safe_load(CEDRA.read_text())
    d.pop("three_d")
    from rover_opt import rover_from_dict

    m = RoverModel(rover_from_dict(d), load_terrain(BUMP))
    c = m.kin.assemble(-1.0, m.theta0, m.kin.guess(-1.0))
    ch = GeometricChecks(m, reference_pose(m, c, m.theta0))
    assert not [r for r in ch.rows if r.kind == "side_slope_locked_deg"]
    assert all(math.isnan(v) for v in route_tipover(m, c[None, :], m.theta0).values()
               for v in v)


def _study(tmp_path, change=lambda d: None):
    d = yaml.safe_load(SIDE.read_text())
    d["rover"], d["terrain"] = str(CEDRA), str(BUMP)
    change(d)
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


def test_a_study_keeps_the_side_slope_it_is_asked_for(tmp_path):
    """The shipped study: 30° with the suspension free, which CEDRA as described misses
    (28.5° on the bump): the re-run keeps it, or the design is not reported optimal."""
    out = tmp_path / "run"
    code = main(["study", str(_study(tmp_path)), "--quick", "--out", str(out), "--quiet"])
    s = json.loads((out / "summary.json").read_text())
    assert code == (0 if s["status"] == "optimal" else 1)
    assert s["initial"]["tipover_side_slope_deg"] < 30
    if s["status"] == "optimal":
        assert s["optimized"]["tipover_side_slope_deg"] >= 30 - 1e-6
    assert (s["optimized"]["tipover_side_slope_deg"] >= 30 - 1e-6) or any(
        "side slope" in v for v in s["verification_violations"])


def test_a_locked_side_slope_binds_and_is_kept(tmp_path):
    out = tmp_path / "run"
    p = _study(tmp_path, lambda d: d["constraints"].update(
        stability={"side_slope_locked_deg": 56}))
    code = main(["study", str(p), "--quick", "--out", str(out), "--quiet"])
    s = json.loads((out / "summary.json").read_text())
    assert code == (0 if s["status"] == "optimal" else 1)
    assert any(b.startswith("side slope (locked)") for b in s["binding_constraints"])
    side = s["optimized"]["tipover_side_slope_locked_deg"]
    assert (side >= 56 - 1e-6) == (s["status"] == "optimal" or not any(
        "side slope (locked)" in v for v in s["verification_violations"]))
    assert side > s["initial"]["tipover_side_slope_locked_deg"] + 1.0  # 53.5° as described
    # The suspension free, the rover stands on less (a bogie wheel lifts first).
    assert s["optimized"]["tipover_side_slope_deg"] < side


def test_the_flat_pose_angle_agrees_with_the_stability_command(tmp_path, capsys):
    m = RoverModel(load_rover(CEDRA), load_terrain(BUMP))
    C = m.kin.march(np.array([-1.5]), m.theta0)
    assert main(["stability", str(CEDRA), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    s = support(m, C[0])  # flat ground before the bump: the flat pose
    tip = route_tipover(m, C, m.theta0)
    assert tip["side_slope_locked"][0] == pytest.approx(d["side_slope_locked_deg"], abs=1e-5)
    assert tip["side_slope"][0] == pytest.approx(d["side_slope_deg"], abs=1e-3)
    assert s.least_tipover_angle()[0] == pytest.approx(math.radians(d["least_deg"]), abs=1e-7)


BAD = [
    (lambda d: d["constraints"].update(stability={}),
     r"constraints\.stability: give side_slope_deg \(the suspension free\) or "),
    (lambda d: d["constraints"].update(stability={"side_slope_locked_deg": 95}),
     r"constraints\.stability\.side_slope_locked_deg: must be"),
    (lambda d: d["constraints"].update(stability={"side_slope_locked_deg": "steep"}),
     r"constraints\.stability\.side_slope_locked_deg: must be a number"),
    (lambda d: d["constraints"].update(stability={"side": 30}),
     r"constraints\.stability\.side: unknown key"),
]


@pytest.mark.parametrize("change,msg", BAD)
def test_bad_stability_constraints_name_the_key(tmp_path, change, msg):
    with pytest.raises(ConfigError, match=msg):
        load_study(_study(tmp_path, change))


def test_a_rover_without_a_track_is_refused_the_constraint(tmp_path):
    d = yaml.safe_load(CEDRA.read_text())
    d.pop("three_d")
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(d))
    p = _study(tmp_path, lambda s: s.update(rover=str(tmp_path / "r.yaml")))
    with pytest.raises(ConfigError, match=r"constraints\.stability: the rover 'cedra' has no "
                                          r"three_d\.track"):
        load_study(p)


def test_the_nlp_free_side_slope_rows_are_the_lp(tmp_path):
    """At the start, per node: the ΔN rows hold (the load shift that does no work in the
    bogie's motion and balances the roll moment, by least squares) and the rows keeping every
    pair's wheels loaded all hold exactly where the numeric LP stands the rover on α0."""
    from rover_opt.design.nlp import DesignProblem, DesignVariable
    from rover_opt.rover.stability import FreeSideSlope

    m = RoverModel(load_rover(CEDRA), load_terrain(BUMP))
    lo, hi = m.kin.route(m.theta0)
    xs = np.linspace(lo, hi, 9)
    alpha = 40.0  # 47.3° on the flat, less on the bump
    lim = Limits.for_rover(m.rover, side_slope_deg=alpha)
    prob = DesignProblem(m, [DesignVariable("k", m.param("k"), 300.0, 700.0)], xs, 0.2, lim)
    v = prob.node_values(prob.x0())
    eqn, inn = prob.nodes.eq_names, prob.nodes.ineq_names
    e = [i for i, n in enumerate(eqn) if n.startswith("side slope")]
    k = [i for i, n in enumerate(inn) if n.startswith("side slope")]
    assert len(e) == m.nc + m.nw + 1 and len(k) == 4  # per coordinate, the roll; two pairs
    assert np.abs(v["eq"][e]).max() < 1e-9
    free = FreeSideSlope(m)
    holds = []
    for i, r in enumerate(prob.warm.traction):
        angle = min(free.at(prob.warm.C[i], m.theta0, r.N))
        assert (v["ineq"][k, i].min() >= -1e-12) == (angle >= alpha - 1e-9)
        holds.append(angle >= alpha)
    assert any(holds) and not all(holds)  # the limit bites somewhere on the bump
