"""`rover-opt traverse` on soft soil: the library's summary, the run folder, the stuck answer
with where, and one-line errors for the soil and wheel keys of terrain and rover files."""

import json

import pytest
import yaml

from rover_opt.cli import main
from rover_opt.core.errors import ConfigError
from rover_opt.ground.terrain_file import terrain_from_dict
from rover_opt.rover.rover_file import rover_from_dict
from tests.common import CEDRA, ROOT

SAND = str(ROOT / "configs" / "sand_bump.yaml")
FAST = ["--step", "0.05", "--quiet"]


def test_sand_bump_json(capsys):
    """The shipped sand bump: crossed with a traction controller on soil, with slips within
    the limit and a drawbar margin ≥ 0; the rigid ground's energy is far below the sand's."""
    assert main(["traverse", str(CEDRA), "--terrain", SAND, "--json", *FAST]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["grounds"] == ["lete_sand"] and s["speed_m_s"] == 0.2
    opt = s["optimal"]
    assert opt["feasible"] and opt["infeasible_stretches"] == []
    assert 0 < opt["max_slip"]["value"] <= s["max_slip_allowed"] + 1e-9
    assert opt["min_drawbar_margin"]["value"] >= -1e-6
    assert 1e-3 < opt["max_sinkage_m"]["value"] < 0.02
    assert opt["energy_J"] > 100 * s["rigid_energy_J"]
    # Per metre of the reference wheel centre's path, whose length the route's ends bound.
    from rover_opt import RoverModel, load_rover, load_terrain

    m = RoverModel(load_rover(CEDRA), load_terrain(SAND))
    lo, hi = m.kin.route(m.theta0)
    assert hi - lo <= s["distance_m"] <= 1.05 * (hi - lo)  # a 4 cm bump: a little longer
    assert opt["energy_J_per_m"] == pytest.approx(opt["energy_J"] / s["distance_m"], rel=1e-12)
    assert s["wheel"] == {"radius_m": 0.1, "width_m": 0.1, "grouser_height_m": 0.0}


def test_stuck_names_where_and_why_and_exits_1(capsys):
    assert main(["traverse", str(CEDRA), "--soil", "soft_sand", *FAST]) == 1
    err = capsys.readouterr().err
    assert "cannot cross this soil" in err and "x_w2 in [" in err
    assert "needs a pull of" in err and "soft_sand gives it" in err


def _strict(text):
    def refuse(c):
        raise ValueError(f"non-standard JSON constant {c}")
    return json.loads(text, parse_constant=refuse)


def test_json_is_strict_and_says_why(capsys):
    """Equal torques stick on the sand bump: no Infinity or NaN in the JSON (null instead),
    and each stuck stretch has its reason."""
    assert main(["traverse", str(CEDRA), "--terrain", SAND, "--json", *FAST]) == 0
    s = _strict(capsys.readouterr().out)
    eq = s["equal"]
    assert not eq["feasible"] and eq["energy_J"] is None
    assert len(eq["stuck_because"]) == len(eq["infeasible_stretches"]) >= 1
    assert s["optimal"]["stuck_because"] == []


def test_a_soil_that_swallows_the_wheel(tmp_path, capsys):
    soil = tmp_path / "mud.yaml"
    soil.write_text(yaml.safe_dump({"soil": {"n": 1.1, "k_c": 0.0, "k_phi": 1.0,
                                             "cohesion": 0.0, "friction_angle": 30.0,
                                             "shear_modulus": 0.01}}))
    assert main(["traverse", str(CEDRA), "--soil", str(soil), "--step", "0.5", "--quiet"]) == 1
    assert "sinks to its axle" in capsys.readouterr().err


def test_a_crossing_never_has_a_negative_margin(tmp_path, capsys):
    """Soft sand's pull peaks below the slip limit: the margin is the most pull within it, so
    a crossing's least margin is not below zero (it was, taken at the limit)."""
    t = tmp_path / "patch.yaml"
    t.write_text(yaml.safe_dump({"name": "patch", "features": [
        {"type": "bump", "height": 0.04, "width": 0.3, "centre": 0.0}],
        "soil_patches": [{"from": -0.3, "to": 0.3, "soil": "soft_sand"}]}))
    assert main(["traverse", str(CEDRA), "--terrain", str(t), "--json", *FAST]) == 0
    opt = _strict(capsys.readouterr().out)["optimal"]
    assert opt["feasible"] and opt["min_drawbar_margin"]["value"] > -1e-6


def test_out_folder(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["traverse", str(CEDRA), "--terrain", SAND, "--out", str(out), *FAST]) == 0
    assert {p.name for p in out.iterdir()} >= {"soil.csv", "soil.png", "summary.json"}
    head = (out / "soil.csv").read_text().splitlines()[0].split(",")
    assert {"x_w2", "controller", "feasible", "power_W", "slip_w1", "sinkage_m_w4"} <= set(head)
    assert main(["traverse", str(CEDRA), "--terrain", SAND, "--out", str(out), *FAST]) == 2
    assert "--force" in capsys.readouterr().err


def _rover(tmp_path, **wheel):
    d = yaml.safe_load(CEDRA.read_text())
    d["wheel"] = {k: v for k, v in {**d["wheel"], **wheel}.items() if v is not None}
    p = tmp_path / "rover.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


@pytest.mark.parametrize(("argv", "match"), [
    (["--soil", "clay"], "unknown soil 'clay'"),
    (["--soil", "dry_sand", "--speed", "-1"], "--speed"),
    (["--soil", "dry_sand", "--speed", "0.7"], "above the rover's top speed"),
    (["--soil", "dry_sand", "--step", "2e-5"], "on soil at most 5000"),
    (["--soil", "x" * 5000], "unknown soil"),
])
def test_bad_flags(argv, match, capsys):
    assert main(["traverse", str(CEDRA), *FAST, *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and len(err.splitlines()) == 1


def test_a_rover_without_width(tmp_path, capsys):
    p = _rover(tmp_path, width=None)
    assert main(["traverse", str(p), "--soil", "dry_sand", *FAST]) == 2
    err = capsys.readouterr().err.strip()
    assert "wheel.width" in err and len(err.splitlines()) == 1


def test_validate_mujoco_refuses_soil(capsys):
    assert main(["validate-mujoco", str(CEDRA), "--terrain", SAND]) == 2
    assert "MuJoCo has no soft soil" in capsys.readouterr().err


@pytest.mark.parametrize(("extra", "match"), [
    ({"soil": 5}, "soil: must be a preset's name or a mapping"),
    ({"soil": "clay"}, "unknown soil 'clay'"),
    ({"soil": {"n": 1.0}}, "soil"),
    ({"soil_patches": {"from": 0}}, "soil_patches: must be a list"),
    ({"soil_patches": [{"from": 1.0, "to": 0.5, "soil": "dry_sand"}]},
     r"soil_patches\[0\].to: must be greater than from"),
    ({"soil_patches": [{"from": 0.0, "to": 0.5}]}, r"soil_patches\[0\]"),
    ({"soil_patches": [{"from": 0.0, "to": 0.5, "soil": "dry_sand", "depth": 1}]},
     r"soil_patches\[0\].depth"),
    ({"soil_patches": [{"from": "a", "to": 0.5, "soil": "dry_sand"}]},
     r"soil_patches\[0\].from"),
])
def test_terrain_soil_keys(extra, match):
    with pytest.raises(ConfigError, match=match):
        terrain_from_dict({"name": "t", **extra}, "t.yaml")


def test_terrain_patches_override_the_soil():
    t = terrain_from_dict({"soil": "dry_sand", "soil_patches": [
        {"from": 0.0, "to": 0.5, "soil": "soft_sand"},
        {"from": 1.0, "to": 2.0, "soil": {"n": 1.1, "k_c": 1e3, "k_phi": 1e6, "cohesion": 0.0,
                                          "friction_angle": 30, "shear_modulus": 0.01}}]},
        "t.yaml")
    assert t.soft and t.soil_at(-1.0).name == "dry_sand"
    assert t.soil_at(0.25).name == "soft_sand" and t.soil_at(1.5).k_phi == 1e6
    assert not terrain_from_dict({}, "t.yaml").soft


@pytest.mark.parametrize(("wheel", "ground", "match"), [
    ({"width": -0.1}, {}, "wheel.width"),
    ({"width": "nope"}, {}, "wheel.width"),
    ({"grousers": {"count": -1, "height": 0.01}}, {}, "wheel.grousers.count"),
    ({"grousers": {"count": 12}}, {}, "wheel.grousers"),
    ({"grousers": {"count": 12, "height": 0.01, "angle": 3}}, {}, "wheel.grousers.angle"),
    ({}, {"max_slip": 1.5}, "ground.max_slip"),
    ({}, {"max_slip": 0}, "ground.max_slip"),
])
def test_rover_soil_keys(wheel, ground, match):
    d = yaml.safe_load(CEDRA.read_text())
    d["wheel"].update(wheel)
    d["ground"].update(ground)
    with pytest.raises(ConfigError, match=match):
        rover_from_dict(d, "r.yaml")


def test_a_grouser_taller_than_the_wheel(tmp_path, capsys):
    p = _rover(tmp_path, grousers={"count": 12, "height": 0.5})
    assert main(["traverse", str(p), "--soil", "dry_sand", *FAST]) == 2
    err = capsys.readouterr().err.strip()
    assert "wheel.grousers.height" in err and "must be in [0, 0.1]" in err
