"""Inputs that scale (issue 26, items 4–6 in part): terrain lengths in wheel radii, resolved
where a terrain meets a rover; a comparison's motors normalized (the same, or as strong per
weight); compare.png's better-way labels, its fixed progress total and its stderr reason."""

import json
import math
import re

import numpy as np
import pandas as pd
import pytest

from rover_opt.cli import main
from rover_opt.core.errors import ConfigError
from rover_opt.design.compare import load_compare, stall_pull_per_weight, total_mass
from rover_opt.design.compare.normalize import no_load_ground_speed
from rover_opt.design.compare.spec import BETTER
from rover_opt.design.study import load_study
from rover_opt.ground.terrain_file import load_terrain, terrain_from_dict
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.rover_file import load_rover
from rover_opt.rover.templates import template_text
from tests.common import BUMP, CEDRA, ROOT

BUMP_R = ROOT / "configs" / "bump_r.yaml"
XS = np.linspace(-1.5, 1.5, 61)


def _heights(t):
    return np.array([float(t.y(x)) for x in XS])


# ---- terrain lengths in wheel radii -----------------------------------------------------------

def test_the_bump_in_radii_is_the_bump_for_r_0_1():
    np.testing.assert_allclose(_heights(load_terrain(BUMP_R, 0.10)),
                               _heights(load_terrain(BUMP)), atol=1e-15)
    big = load_terrain(BUMP_R, 0.20)
    assert big.features[0].height == pytest.approx(0.45) and big.features[0].width == \
        pytest.approx(0.45)


def test_units_and_per_value_units_mix():
    r = 0.08
    d = {"name": "t", "units": "r", "route": {"start": -10, "end": "1.0 m"},
         "features": [{"type": "step", "height": 0.8, "at": "0.3 m", "corner_radius": 0.25},
                      {"type": "ramp", "from": 2, "to": 4, "height": "-0.05 m"},
                      {"type": "sine", "amplitude": 0.1, "wavelength": 5, "from": -8, "to": -4}],
         "soil_patches": [{"from": -3, "to": "0.1 m", "soil": "dry_sand"}], "smoothing": 0.0125}
    t = terrain_from_dict(d, "t.yaml", wheel_radius=r)
    step, ramp, sine = t.features
    assert (step.height, step.at, step.corner_radius) == pytest.approx((0.8 * r, 0.3, 0.25 * r))
    assert (ramp.start, ramp.end, ramp.height) == pytest.approx((2 * r, 4 * r, -0.05))
    assert (sine.amplitude, sine.wavelength) == pytest.approx((0.1 * r, 5 * r))
    assert t.route == pytest.approx((-10 * r, 1.0))
    assert t.soil_patches[0][:2] == pytest.approx((-3 * r, 0.1))
    assert t.smoothing == pytest.approx(0.0125 * r)
    # In metres by default; a text in radii still scales.
    m = terrain_from_dict({"features": [{"type": "bump", "height": "2.25 r", "width": 0.225}]},
                          "m.yaml", wheel_radius=0.1)
    assert (m.features[0].height, m.features[0].width) == pytest.approx((0.225, 0.225))


@pytest.mark.parametrize(("d", "r", "match"), [
    ({"units": "r", "features": [{"type": "bump", "height": 1, "width": 1}]}, None,
     r"t.yaml: features\[0\].height: is in wheel radii \(r\), and this terrain is read without "
     r"a rover: give the rover it is for"),
    ({"features": [{"type": "step", "height": "0.8 r", "at": 0}]}, None,
     r"features\[0\].height: is in wheel radii"),
    ({"units": "km"}, 0.1, r"units: unknown 'km'; allowed: m \(metres, the default\) or r"),
    ({"features": [{"type": "step", "height": "0.8 cm", "at": 0}]}, 0.1,
     r"features\[0\].height: must be a length: a number \(m\) or a number and its unit, e\.g\. "
     r"'1.5 r'"),
    ({"units": "r", "features": [{"type": "step", "height": "r", "at": 0}]}, 0.1,
     r"features\[0\].height: must be a length: a number \(r\)"),
    ({"units": "r", "profile": {"file": "g.csv"}}, 0.1, r"units: a measured profile is in "
     r"metres"),
    ({"units": "r", "features": [{"type": "bump", "height": 1e6, "width": 1}]}, 0.1,
     r"features\[0\].height: must be in"),
    # Not a feature, not a route: the keys' own checks say so, after the lengths.
    ({"units": "r", "features": [{"type": ["bump"], "height": 1}]}, 0.1,
     r"features\[0\].type: unknown \['bump'\]"),
    ({"units": "r", "features": [1]}, 0.1, r"features\[0\]: must be a mapping"),
    ({"units": "r", "route": [0, 1]}, 0.1, r"route: must be a mapping with keys start and end"),
    ({"units": "r", "soil_patches": {"from": 0}}, 0.1, r"soil_patches: must be a list"),
])
def test_bad_lengths_are_refused_with_the_key(d, r, match):
    with pytest.raises(ConfigError, match=match):
        terrain_from_dict(d, "t.yaml", wheel_radius=r)


def test_a_command_builds_the_terrain_for_its_rover(tmp_path, capsys):
    """`check` and a model from files take r from the rover: the route of a rover twice the
    size on the bump in radii is twice as long."""
    big = tmp_path / "big.yaml"
    big.write_text(template_text("shrimp", "big", wheel_radius=0.2, mass=64.0))
    assert main(["check", str(BUMP_R), "--rover", str(CEDRA)]) == 0
    small = re.search(r"route \[(\S+), (\S+)\] m", capsys.readouterr().out).groups()
    assert main(["check", str(BUMP_R), "--rover", str(big)]) == 0
    large = re.search(r"route \[(\S+), (\S+)\] m", capsys.readouterr().out).groups()
    # The route's ends are r + 5 cm beyond the features: all but the 5 cm scale with r.
    for a, b in zip(small, large, strict=True):
        assert float(b) == pytest.approx(2 * float(a) - math.copysign(0.05, float(a)), abs=2e-3)
    m = RoverModel.from_files(big, BUMP_R)
    assert m.terrain.features[0].height == pytest.approx(0.45)
    assert main(["stability", str(big), "--terrain", str(BUMP_R), "--step", "0.1",
                 "--json"]) == 0


def test_a_study_builds_its_terrains_with_its_rover(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text(template_text("rocker-bogie", "big", wheel_radius=0.15))
    for key in ("terrain: " + str(BUMP_R), "terrains: [{file: " + str(BUMP_R) + "}]"):
        st = tmp_path / "s.yaml"
        st.write_text(f"rover: {big}\n{key}\nobjective: energy\nnodes: 10\n"
                      "design: {l1: {lower: 0.8, upper: 0.9}}\n")
        study, rover, terrain = load_study(st)
        terrains = [sc.terrain for sc in study.scenarios] or [terrain]
        assert [t.features[0].height for t in terrains] == pytest.approx([2.25 * 0.15])
    # A scenario that overrides the radius has the ground of that radius.
    st.write_text(f"rover: {big}\nterrains: [{{file: {BUMP_R}, name: a}}, {{file: {BUMP_R}, "
                  "name: b, overrides: {r: 0.12}}]\nobjective: energy\nnodes: 10\n"
                  "design: {l1: {lower: 0.8, upper: 0.9}}\n")
    study = load_study(st)[0]
    assert [sc.terrain.features[0].height for sc in study.scenarios] == pytest.approx(
        [2.25 * 0.15, 2.25 * 0.12])


# ---- a comparison's motors ----------------------------------------------------------------------

def _study(tmp_path, name, rover, design, extra=""):
    f = tmp_path / f"{name}.yaml"
    f.write_text(f"name: {name}\nrover: {rover}\nterrain: {ROOT / 'configs' / 'flat.yaml'}\n"
                 f"objective: energy\nnodes: 5\ndesign: {design}\n{extra}")
    return f


@pytest.fixture(scope="module")
def two_rovers(tmp_path_factory):
    """A four-wheel-bogie of 20 kg and 4 wheels on r = 0.15 m, and the rocker-bogie (32 kg, 6
    wheels, r = 0.10 m): a study of each, the first one stopped after one iteration."""
    tmp = tmp_path_factory.mktemp("motors")
    fwb = tmp / "fwb.yaml"
    fwb.write_text(template_text("four-wheel-bogie", "fwb", wheel_radius=0.15))
    a = _study(tmp, "st_a", fwb, "{l1: {lower: 0.6, upper: 0.9}}", "solver: {max_iter: 1}\n")
    b = _study(tmp, "st_b", ROOT / "configs" / "rocker_bogie.yaml",
               "{l1: {lower: 0.5, upper: 0.6}}")
    return tmp, a, b


def _cmp(tmp, a, b, normalize, extra=""):
    f = tmp / "cmp.yaml"
    f.write_text(f"name: cmpm\nstudies: [{a}, {b}]\nnormalize: {normalize}\nclimb: false\n"
                 + extra)
    return f


def test_motors_per_weight_give_every_rover_the_same_strength(two_rovers):
    tmp, a, b = two_rovers
    c = load_compare(_cmp(tmp, a, b, "{motors: per_weight}"))
    fwb, rb = c.rovers["fwb"], c.rovers["rocker_bogie"]
    assert fwb["stall_pull_per_weight"] == pytest.approx(rb["stall_pull_per_weight"], rel=1e-12)
    assert fwb["no_load_ground_speed_m_s"] == pytest.approx(rb["no_load_ground_speed_m_s"],
                                                            rel=1e-12)
    # The rover as written to inputs/ (what the studies run), checked independently: pull at
    # stall over weight, and the copper loss per weight at the same pull per weight,
    # c·(F·r/n)²·n / M with F ∝ M: c·r²·M/n.
    loaded = {}
    for k in ("fwb", "rocker_bogie"):
        p = tmp / f"in_{k}.yaml"
        p.write_text(c.files[f"rover_{k}.yaml"])
        loaded[k] = load_rover(p)
    f, r = loaded["fwb"], loaded["rocker_bogie"]
    assert f.motors.stall_torque * 4 / (0.15 * 20.0 * 9.81) == pytest.approx(
        r.motors.stall_torque * 6 / (0.10 * 32.0 * 9.81), rel=1e-12)
    # The first rover (fwb) is the reference: the rocker-bogie gets its no-load ground speed.
    assert r.motors.no_load_speed * 0.10 == pytest.approx(f.motors.no_load_speed * 0.15,
                                                          rel=1e-12)
    assert f.motors == load_rover(tmp / "fwb.yaml").motors
    loss = {k: v.motors.loss_coefficient * v.parameters["r"] ** 2 * total_mass(v) / sum(v.counts)
            for k, v in loaded.items()}
    assert loss["fwb"] == pytest.approx(loss["rocker_bogie"], rel=1e-12)
    # The rocker-bogie's own motors are another strength: the normalization changed them.
    own = load_rover(ROOT / "configs" / "rocker_bogie.yaml")
    assert stall_pull_per_weight(own) != pytest.approx(stall_pull_per_weight(f), rel=1e-2)
    assert no_load_ground_speed(own) != pytest.approx(no_load_ground_speed(f), rel=1e-2)


def test_the_same_motors(two_rovers):
    tmp, a, b = two_rovers
    c = load_compare(_cmp(tmp, a, b, "{motors: same}"))
    fwb = c.rovers["fwb"]["motors"]  # the first rover's: the template's at s = 1.5, q = 1
    assert (fwb["stall_torque"], fwb["no_load_speed"], fwb["loss_coefficient"]) == \
        pytest.approx((6.0 * 1.5, 6.0 / math.sqrt(1.5), 0.11 / 1.5**1.5), rel=1e-5)
    assert c.rovers["rocker_bogie"]["motors"] == fwb


@pytest.mark.parametrize(("norm", "match"), [
    ("{motors: strongest}", r"normalize.motors: unknown 'strongest'; allowed: same"),
    ("{motors: [1]}", r"normalize.motors: unknown \[1\]"),
    ("{motors: per_weight, wheel_radius: 0.01}", r"normalize.motors: rover 'fwb' with the "
     r"motors of 'fwb' \(per_weight\): motors.no_load_speed: must be above the wheels' rate"),
])
def test_bad_motor_normalizations(two_rovers, norm, match):
    tmp, a, b = two_rovers
    with pytest.raises(ConfigError, match=match):
        load_compare(_cmp(tmp, a, b, norm))


def test_a_compare_run_says_why_counts_to_a_fixed_total_and_labels_its_axes(two_rovers,
                                                                            capsys):
    """One run (about 10 s): a study not converged, the designs scored on flat ground."""
    tmp, a, b = two_rovers
    spec = _cmp(tmp, a, b, "{motors: per_weight}", "draw_on: flat\n")
    out = tmp / "run"
    assert main(["compare", str(spec), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert re.fullmatch(r"rover-opt: not every study is optimal: st_a not_converged \(Ipopt: "
                        r"Maximum_Iterations_Exceeded[^)]*\) \(each folder's summary.json says "
                        r"more\)", last), last
    s = json.loads((out / "summary.json").read_text())
    assert set(s["not_optimal_because"]) == {"st_a"}
    assert s["statuses"] == {"st_a": "not_converged", "st_b": "optimal"}
    # 2 studies, 2 initial designs and 2 designs scored: the total known from the first line.
    counts = [tuple(map(int, m)) for m in re.findall(r"\[cmpm\] (\d+)/(\d+) ", err)]
    assert {n for _, n in counts} == {6}
    assert [k for k, _ in counts] == list(range(1, 7))
    cols = [c for c in pd.read_csv(out / "compare.csv").columns
            if c not in ("rover", "design", "status")]
    assert cols and all(BETTER.get(c) in ("lower", "higher") for c in cols)
    assert (out / "compare.png").stat().st_size > 50_000


def test_every_column_has_a_better_way():
    from rover_opt.design.compare.spec import CLIMB_COLUMNS, COURSE_COLUMNS, SOIL_COLUMNS
    from rover_opt.design.verify import METRIC_NAMES
    assert set(BETTER) == {*METRIC_NAMES, *COURSE_COLUMNS, *CLIMB_COLUMNS, *SOIL_COLUMNS}
    assert BETTER["mu_required_optimal"] == "lower" and BETTER["min_normal_margin_N"] == \
        "higher" and BETTER["climb_height_over_r_optimal"] == "higher"
