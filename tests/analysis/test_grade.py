"""`grade`: the steepest uniform slope (docs/model.md §18.3). The slope's statics by hand, the
rigid grade against tan φ ≤ μ, the soil's against its drawbar pull, and the command."""

import json
import math

import numpy as np
import pytest

from rover_opt import RoverModel, load_rover
from rover_opt.analysis.grade import crossed, grade, slope_terrain
from rover_opt.cli import main
from rover_opt.ground.soil import presets
from rover_opt.ground.terrain_file import terrain_from_dict
from rover_opt.ground.wheel_soil import wheel_in_soil
from rover_opt.rover.dynamics import GRAVITY
from rover_opt.rover.traction import TractionController
from tests.common import CEDRA


@pytest.fixture(scope="module")
def cedra():
    return load_rover(CEDRA)


def test_the_slope_carries_the_weight_by_hand(cedra):
    """On the 12° ramp at constant speed the ground's forces sum to the weight's components:
    Σ f_j = m·g·sin α along the slope and Σ N_j = m·g·cos α across it."""
    a = math.radians(12.0)
    m = RoverModel(cedra, terrain_from_dict(slope_terrain(12.0), "<slope>"))
    lo, hi = m.kin.route(m.theta0)
    C = m.kin.march(np.linspace(lo, hi, 3), m.theta0)
    T = m.evaluate_route(C, m.theta0)
    weight = GRAVITY * float(m.cg(c=C[1], theta=m.theta0)["mass"])
    for i in range(3):
        q = TractionController(m).solve(T.at(i), 0.2)
        assert q.f.sum() == pytest.approx(weight * math.sin(a), rel=1e-6)
        assert q.N.sum() == pytest.approx(weight * math.cos(a), rel=1e-6)


def test_rigid_grade_is_below_atan_mu(cedra):
    """Σf/ΣN = tan α, so some wheel needs at least tan α: no controller climbs beyond
    atan μ; the optimal one gets within a few degrees of it, equal torques less far."""
    g = grade(cedra, None, tol_deg=1.0)
    lim = math.degrees(math.atan(cedra.ground.mu))
    assert g.flat["optimal"] and not g.at_upper["optimal"]
    assert 0.8 * lim < g.grade_deg["optimal"] <= lim + 1.0
    assert g.grade_deg["equal"] <= g.grade_deg["optimal"]
    # The bisection's answer brackets the change.
    assert crossed(cedra, g.grade_deg["optimal"], None, 0.2)["optimal"]
    assert not crossed(cedra, g.grade_deg["optimal"] + 1.0, None, 0.2)["optimal"]


def test_downhill_grade_is_below_atan_mu_and_says_why(cedra):
    """Down a ramp at constant speed the brakes give Σf = W·sin α against ΣN = W·cos α: no
    controller holds beyond atan μ, and what stops the next steeper slope is friction."""
    g = grade(cedra, None, tol_deg=2.0, downhill=True)
    lim = math.degrees(math.atan(cedra.ground.mu))
    assert g.downhill and g.as_dict()["direction"] == "downhill"
    assert 0.8 * lim < g.grade_deg["optimal"] <= lim + 2.0
    assert g.limited_by["optimal"].startswith("friction: it needs μ = ")
    need = float(g.limited_by["optimal"].split("= ")[1].split(" >")[0])
    assert need > cedra.ground.mu
    assert crossed(cedra, -g.grade_deg["optimal"], None, 0.2)["optimal"]


def test_grade_refuses_mu_on_soil(capsys):
    from rover_opt.cli import main
    from tests.common import CEDRA

    assert main(["grade", str(CEDRA), "--soil", "lete_sand", "--mu", "0.5"]) == 2
    assert "--mu: goes with rigid ground" in capsys.readouterr().err


def test_soil_grade_is_bounded_by_the_drawbar_pull(cedra):
    """On sand the slope's pull per load, tan α, must come from the soil: below the largest
    DP/W any wheel of the flat rover develops at the slip limit."""
    soil = presets()["dry_sand"]
    g = grade(cedra, soil, tol_deg=0.5)
    assert g.flat["optimal"]
    assert 0 < g.grade_deg["optimal"] < 10
    assert g.grade_deg["equal"] <= g.grade_deg["optimal"]
    m = RoverModel(cedra, terrain_from_dict(slope_terrain(0.0), "<flat>"))
    lo, _ = m.kin.route(m.theta0)
    t = m.evaluate(m.kin.march(np.array([lo]), m.theta0)[0], m.theta0)
    loads = TractionController(m).solve(t, 0.2).N / np.asarray(m.counts)  # N per wheel
    best = max(wheel_in_soil(soil, 0.1, 0.1, w, cedra.ground.max_slip).drawbar_pull_N / w
               for w in loads)
    assert math.tan(math.radians(g.grade_deg["optimal"])) < best + 0.01


def test_command(capsys):
    assert main(["grade", str(CEDRA), "--soil", "dry_sand", "--tol", "1", "--json",
                 "--quiet"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["ground"] == "dry_sand" and d["optimal"]["crosses_flat"]
    assert d["optimal"]["grade_percent"] == pytest.approx(
        100 * math.tan(math.radians(d["optimal"]["grade_deg"])))


def test_a_controller_that_does_not_cross_flat_ground_has_no_grade(capsys):
    """A hostile trial: the six-wheeler's equal torques stick on flat LETE sand, and the text
    printed 'grade equal 0.00 deg' where the JSON said crosses_flat false."""
    from tests.common import ROOT

    assert main(["grade", str(ROOT / "configs" / "six_wheeler.yaml"), "--soil", "lete_sand",
                 "--tol", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "grade equal    none: it does not hold its speed on flat ground" in out
    assert "grade optimal  2." in out


@pytest.mark.parametrize(("argv", "match"), [
    (["--upper", "70"], "--upper"),
    (["--soil", "clay"], "unknown soil"),
    (["--tol", "0"], "--tol"),
])
def test_bad_flags(argv, match, capsys):
    assert main(["grade", str(CEDRA), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and len(err.splitlines()) == 1
