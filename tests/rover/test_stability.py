"""Static tip-over stability (docs/model.md §19) against hand computations: a box-shaped cart's
tip-over angles from its half-track, wheelbase and centre-of-mass height, the force-angle
measure on an asymmetric polygon, and the tip-over angle as the tilt at which the force-angle
margin (a second formulation) reaches zero."""

import json
import math

import numpy as np
import pytest

from rover_opt import load_rover, load_terrain, rover_from_dict
from rover_opt.analysis.stability import (
    DIRECTIONS,
    flat_pose,
    flat_support,
    pose_angles,
    stability,
)
from rover_opt.cli import main
from rover_opt.core.errors import ConfigError
from rover_opt.rover.stability import Support, side_slope_free
from tests.common import BUMP, CEDRA, cart_dict

TRACK = 0.5


def _box(track=TRACK, **three_d):
    """The cart with a pair of wheels at each end: a rectangle of supports."""
    d = cart_dict()
    for w in d["wheels"]:
        w["count"] = 2
    d["three_d"] = {"track": track, **three_d}
    return rover_from_dict(d)


def test_a_box_tips_at_the_angles_of_its_rectangle():
    model, s = flat_support(_box())
    x = s.points[:, 0]
    h = s.cg[1]  # the contacts are on the ground, y = 0
    assert np.allclose(s.points[:, 1], 0.0, atol=1e-12)
    a = pose_angles(s)
    side = math.degrees(math.atan((TRACK / 2) / h))
    up = math.degrees(math.atan((s.cg[0] - x.min()) / h))     # tips backwards, over the rear
    down = math.degrees(math.atan((x.max() - s.cg[0]) / h))   # forwards, over the front
    assert a["side_slope_locked_deg"] == pytest.approx(side, abs=1e-9)
    assert a["left_deg"] == pytest.approx(a["right_deg"], abs=1e-12)
    assert a["uphill_deg"] == pytest.approx(up, abs=1e-9)
    assert a["downhill_deg"] == pytest.approx(down, abs=1e-9)
    assert a["least_deg"] == pytest.approx(min(side, up, down), abs=1e-9)
    assert a["uphill_edge"] == "rear-left/rear-right" or a["uphill_edge"] == "rear-right/rear-left"
    # The cart's body sits 0.25 of 0.6 m from the rear (and its wheels weigh): nearer the rear
    # axle, so it tips backwards first.
    assert up < down


def test_a_lateral_offset_makes_one_side_steeper_than_the_other():
    _, s = flat_support(_box(), lateral=0.05)
    a = pose_angles(s)
    h = s.cg[1]
    assert a["right_deg"] == pytest.approx(math.degrees(math.atan((TRACK / 2 - 0.05) / h)))
    assert a["left_deg"] == pytest.approx(math.degrees(math.atan((TRACK / 2 + 0.05) / h)))
    assert a["side_slope_locked_deg"] == a["right_deg"]


def _triangle(cg=(0.5, 1.0, 0.0)):
    """An asymmetric support: a right triangle in the ground plane with legs 2 m (x) and
    2 m (z), the centre of mass 1 m above (0.5, 0)."""
    P = np.array([[0.0, 0.0, -1.0], [2.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    return Support(P, ("a", "b", "c"), (0, 1, 2), np.asarray(cg, float), 1.0)


def test_force_angle_measure_by_hand_on_an_asymmetric_polygon():
    s = _triangle()
    beta, edge = s.force_angle(np.array([0.0, -10.0, 0.0]))
    # Each edge: θ = atan(d/h), |d| the horizontal distance to the edge, β = θ·|d|·|f|.
    d_ab, d_bc, d_ca = 1.0, abs(0.5 + 0.0 - 1.0) / math.sqrt(2), 0.5
    hand = [math.atan(d / 1.0) * d * 10.0 for d in (d_ab, d_bc, d_ca)]
    assert beta == pytest.approx(min(hand), rel=1e-12)  # 1.2015 N·m about b–c
    assert s.edge_name(s.edges[edge]) == "b/c"
    # A force whose line meets the ground at (1.5, 0, 0), beyond the hypotenuse x + z = 1:
    # tipping about b–c, the margin negative.
    beta2, edge2 = s.force_angle(np.array([10.0, -10.0, 0.0]))
    assert beta2 < 0 and s.edge_name(s.edges[edge2]) == "b/c"


@pytest.mark.parametrize("psi_deg", [0, 30, 90, 135, 180, 250, 300])
def test_the_tipover_angle_is_where_the_force_angle_margin_vanishes(psi_deg):
    """Two formulations: the closed form from the edges' gravity moments, and Papadopoulos &
    Rey's margin for gravity on a plane tilted that much (zero there, positive just below)."""
    model, s = flat_support(load_rover(CEDRA))
    psi = math.radians(psi_deg)
    a, edge = s.tipover_angle(psi)
    u = np.array([math.cos(psi), 0.0, math.sin(psi)])
    W = s.mass * 9.81

    def g(alpha):
        return W * (-math.cos(alpha) * np.array([0.0, 1.0, 0.0]) + math.sin(alpha) * u)

    beta, e = s.force_angle(g(a))
    assert abs(beta) < 1e-9 * W
    assert s.force_angle(g(a - 1e-4))[0] > 0 > s.force_angle(g(a + 1e-4))[0]


def test_the_least_angle_is_the_least_over_every_direction():
    _, s = flat_support(load_rover(CEDRA))
    least, _ = s.least_tipover_angle()
    sweep = [s.tipover_angle(p)[0] for p in np.linspace(0, 2 * math.pi, 3601)]
    assert min(sweep) == pytest.approx(least, abs=1e-5)
    assert min(sweep) >= least - 1e-12


def test_cedra_flat_angles_and_the_route():
    rep = stability(load_rover(CEDRA), load_terrain(BUMP), step=0.05)
    f = rep.flat
    # Its bogie pairs 0.55 m apart, the centre of mass 0.17 m up: atan(0.275/0.17).
    assert f["side_slope_locked_deg"] == pytest.approx(
        math.degrees(math.atan(0.275 / rep.cg_height_m)))
    assert f["side_slope_deg"] < f["side_slope_locked_deg"] - 5  # free: a bogie wheel lifts
    assert set(DIRECTIONS) <= {k[:-4] for k in f if k.endswith("_deg")}
    # The polar sweep's least is the least angle to its 5° resolution.
    assert rep.polar_deg[:, 1].min() == pytest.approx(f["least_deg"], abs=1.0)
    # Over the bump the rover stands less steeply than at rest on the flat (it tilts).
    assert rep.worst["least_deg"]["value"] < f["least_deg"] - 5
    first = rep.route.iloc[0]
    assert first["side_slope_locked_deg"] == pytest.approx(f["side_slope_locked_deg"], abs=1e-6)
    assert first["side_slope_deg"] == pytest.approx(f["side_slope_deg"], abs=1e-3)


def test_a_rigid_box_stands_as_long_free_as_locked():
    """The cart's pairs are on its one rigid body: no sided link, so the free suspension is
    the locked one and the whole weight can shift to the lower side."""
    model, c = flat_pose(_box())
    fr = side_slope_free(model, c)
    _, s = flat_support(_box())
    assert fr["left_deg"] == pytest.approx(fr["right_deg"], abs=1e-12)
    assert fr["right_deg"] == pytest.approx(pose_angles(s)["side_slope_locked_deg"], abs=1e-6)


def test_cedra_free_side_slope_by_hand():
    """CEDRA: w1 and w4 on the centre line carry no roll; each bogie pair (sided, on one
    hinge) takes ±ΔN2, ±ΔN3 with no moment about its hinge, so ΔN is along one direction d and
    the lighter side lifts at tan α = t·min_j(N_j/2/|d_j|)·Σd/(W·h)."""
    model, c = flat_pose(load_rover(CEDRA))
    T = model.evaluate_route(c[None, :], model.theta0).at(0)
    N = T.ground_forces(0.0, np.zeros(model.nw))[0]
    P = model.kin.positions(c, model.theta0)
    R = model.rover
    hinge = P["P_m"][0]  # the bogie's pivot on the body
    x2, x3 = P[R.wheels[1].centre][0], P[R.wheels[2].centre][0]
    d = np.array([x3 - hinge, -(x2 - hinge)])  # ΔN2·(x2 − h) + ΔN3·(x3 − h) = 0
    d = d * np.sign(d.sum())
    lam = min(N[1] / 2 / abs(d[0]), N[2] / 2 / abs(d[1]))
    W = 9.81 * float(model.cg(c=c, theta=model.theta0)["mass"])
    h = float(np.asarray(model.cg(c=c, theta=model.theta0)["cg"]).ravel()[1])
    hand = math.degrees(math.atan(R.three_d.track * lam * d.sum() / (W * h)))
    assert side_slope_free(model, c)["right_deg"] == pytest.approx(hand, abs=1e-6)  # 47.27°


BAD = [
    (lambda d: d.pop("three_d"), r"three_d\.track: the left-right distance"),
    (lambda d: d["wheels"][0].update(count=3), r"wheels\[0\]\.count: must be 1 .* or 2 .*got 3"),
]


@pytest.mark.parametrize("change,msg", BAD)
def test_what_has_no_support_polygon_is_refused(change, msg):
    import yaml

    d = yaml.safe_load(CEDRA.read_text())
    change(d)
    with pytest.raises(ConfigError, match=msg):
        flat_support(rover_from_dict(d))


def test_cli_json_out_folder_and_refusals(tmp_path, capsys):
    out = tmp_path / "st"
    assert main(["stability", str(CEDRA), "--terrain", str(BUMP), "--step", "0.05", "--json",
                 "--out", str(out), "--quiet"]) == 0
    d = json.loads(capsys.readouterr().out)
    for k in ("side_slope_deg", "side_slope_locked_deg", "uphill_deg", "downhill_deg",
              "least_deg", "track_m"):
        assert isinstance(d[k], float)
    assert d["route"]["states"] > 10 and "least_deg" in d["route"]
    for f in ("summary.json", "polar.png", "stability.csv", "stability.png"):
        assert (out / f).stat().st_size > 0
    # Not overwritten without --force.
    assert main(["stability", str(CEDRA), "--out", str(out), "--quiet"]) == 2
    assert "exists" in capsys.readouterr().err
    # A centre of mass beyond the wheels tips over at rest: said, exit 1; and one that lifts
    # a wheel of a pair at rest, the suspension free (a hostile-input trial: exit 0 before).
    assert main(["stability", str(CEDRA), "--lateral", "0.4", "--quiet"]) == 1
    cap = capsys.readouterr()
    assert "tips over at rest" in cap.err
    # ... and no table of angles it would not hold (−89° per direction, before).
    assert "does not stand" in cap.out and " deg" not in cap.out
    assert main(["stability", str(CEDRA), "--lateral", "10", "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert d["standing"] is False and d["uphill_deg"] is None and d["least_deg"] < 0
    assert main(["stability", str(CEDRA), "--lateral", "0.2", "--quiet"]) == 1
    cap = capsys.readouterr()
    assert "a wheel of a pair lifts at rest" in cap.err
    # The offset in the header, and no negative "angle" for the free side slope.
    assert "0.2 m to the right" in cap.out and "side slope           none" in cap.out
    assert main(["stability", str(CEDRA), "--lateral", "-10", "--quiet"]) == 1
    assert "10 m to the left" in capsys.readouterr().out
    assert main(["stability", str(CEDRA), "--track", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--track" in err and "Traceback" not in err
