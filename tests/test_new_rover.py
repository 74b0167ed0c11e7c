"""Writing a rover (issue 26, item 2): `rover-opt new` for the three topologies (they check,
draw and simulate), its flags and --force, the physics of its scaling, the complete commented
description of docs/model.md §3.8, and the root wheel's centre named as the anchor point."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from rover_opt.analysis.friction import friction_profile
from rover_opt.cli import main
from rover_opt.core.config import read_yaml
from rover_opt.core.errors import ArgumentError, ConfigError
from rover_opt.design.compare import total_mass
from rover_opt.ground.terrain_file import load_terrain
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.rover_file import TOP_KEYS, load_rover, rover_from_dict
from rover_opt.rover.templates import TOPOLOGIES, scaling, template, template_text
from tests.common import BUMP, CEDRA, ROOT

BUMP_R = ROOT / "configs" / "bump_r.yaml"


@pytest.mark.parametrize("topology", list(TOPOLOGIES))
def test_a_new_rover_checks_draws_and_simulates(topology, tmp_path, capsys):
    f = tmp_path / "mine.yaml"
    assert main(["new", "my rover", "--topology", topology, "--out", str(f)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert main(["check", str(f)]) == 0
    assert capsys.readouterr().out.startswith("ok: rover my rover")
    assert main(["draw", str(f), "--out", str(tmp_path / "d.png")]) == 0
    assert (tmp_path / "d.png").stat().st_size > 10_000
    # Over the shipped bump, at its drive speed: the traction controller finds torques everywhere.
    out = tmp_path / "sim"
    assert main(["simulate", str(f), "--terrain", str(BUMP), "--step", "0.02", "--out",
                 str(out), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["qp_feasible_everywhere"] is True
    r = load_rover(f)
    assert total_mass(r) == pytest.approx(TOPOLOGIES[topology], rel=1e-12)
    assert "${" not in f.read_text() and "# " in f.read_text()  # rendered, and commented


@pytest.mark.parametrize(("topology", "shipped"), [("shrimp", "cedra.yaml"),
                                                   ("rocker-bogie", "rocker_bogie.yaml")])
def test_the_reference_size_is_the_shipped_rover(topology, shipped):
    t, ref = template(topology, "x"), load_rover(ROOT / "configs" / shipped)
    assert t.parameters == ref.parameters
    assert (t.motors, t.drive, t.ground, t.wheels, t.points, t.loops, t.springs, t.bodies) == \
        (ref.motors, ref.drive, ref.ground, ref.wheels, ref.points, ref.loops, ref.springs,
         ref.bodies)
    assert t.three_d == ref.three_d and t.wheel_width == ref.wheel_width


@pytest.mark.parametrize(("args", "match"), [
    (["--topology", "tank"], r"argument --topology: invalid choice: 'tank'"),
    (["--wheel-radius", "0"], r"argument --wheel-radius: must be in \[0.005, 1\]"),
    (["--wheel-radius", "-0.1"], r"argument --wheel-radius: must be in"),
    (["--wheel-radius", "inf"], r"argument --wheel-radius: must be a finite number"),
    (["--wheel-radius", "3"], r"argument --wheel-radius: must be in \[0.005, 1\] \(m\), got 3"),
    (["--mass", "nan"], r"argument --mass: must be a finite number \(kg\)"),
    (["--mass", "0"], r"argument --mass: must be in \[0.05, 100000\]"),
    (["--mass", "ten"], r"argument --mass: must be a number \(kg\), got 'ten'"),
    (["--mass", "1e5", "--wheel-radius", "0.005"], r"--mass: 100000 kg on wheels of 0.005 m "
     r"makes parameters\.k of the shrimp must be in"),
    (["--colour", "red"], r"unrecognized arguments: --colour red"),
])
def test_bad_flags_are_one_line_errors(args, match, tmp_path, capsys):
    f = tmp_path / "r.yaml"
    topo = [] if "--topology" in args else ["--topology", "shrimp"]
    assert main(["new", "r", *topo, *args, "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and re.search(match, err), err
    assert not f.exists()


@pytest.mark.parametrize(("argv", "match"), [
    (["new", "r", "--topology", "shrimp", "--out", "r.txt"], r"--out: must be a .yaml or .yml "
     r"file, got r.txt"),
    (["new", "r", "--topology", "shrimp"], r"the following arguments are required: --out"),
    (["new", "r", "--out", "r.yaml"], r"the following arguments are required: --topology"),
    (["new", "--topology", "shrimp", "--out", "r.yaml"], r"required: NAME"),
])
def test_missing_or_bad_out_and_name(argv, match, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert re.search(match, capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["a/b", "-", " x", "x" * 101, "ro;ver"])
def test_a_bad_name_is_refused(name, tmp_path, capsys):
    f = tmp_path / "r.yaml"
    assert main(["new", name, "--topology", "shrimp", "--out", str(f)]) == 2
    assert re.search(r"NAME: must be 1 to 100 printable characters|expected one argument",
                     capsys.readouterr().err)
    assert not f.exists()


@pytest.mark.parametrize("name", ["null", "yes", "1e3", "0x10", "1_000", "2001-01-01"])
def test_a_name_yaml_would_read_as_no_text_is_written_as_text(name, tmp_path, capsys):
    """A hostile trial: `null` was refused naming --mass, `1e3` wrote a file check refused,
    `0x10` became rover 16."""
    f = tmp_path / "r.yaml"
    assert main(["new", name, "--topology", "shrimp", "--out", str(f)]) == 0
    assert load_rover(f).name == name
    assert main(["check", str(f)]) == 0


def test_new_refuses_to_overwrite_without_force(tmp_path, capsys):
    f = tmp_path / "r.yaml"
    f.write_text("mine\n")
    assert main(["new", "r", "--topology", "shrimp", "--out", str(f)]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert f.read_text() == "mine\n"
    assert main(["new", "r", "--topology", "shrimp", "--out", str(f), "--force"]) == 0
    assert load_rover(f).name == "r"
    assert [p.name for p in tmp_path.iterdir()] == ["r.yaml"]  # no temporary file left


def test_library_errors_name_the_argument():
    with pytest.raises(ArgumentError, match="topology: unknown 'tank'"):
        scaling("tank")
    with pytest.raises(ArgumentError, match=r"wheel_radius: must be a finite number"):
        scaling("shrimp", wheel_radius=float("nan"))
    with pytest.raises(ArgumentError, match=r"name: must be 1 to"):
        template_text("shrimp", "../x")


def test_the_scaling_follows_dimensional_analysis():
    a = template("four-wheel-bogie", "a")
    b = template("four-wheel-bogie", "b", wheel_radius=0.2, mass=80.0)
    s, q = 2.0, 4.0
    for k in ("l1", "l2", "l3", "l4", "r", "L1", "L2"):
        assert b.parameters[k] == pytest.approx(s * a.parameters[k], rel=1e-12)
    for k in ("m_body", "m_wheel"):
        assert b.parameters[k] == pytest.approx(q * a.parameters[k], rel=1e-12)
    for k in ("I_body", "I_wheel"):
        assert b.parameters[k] == pytest.approx(q * s**2 * a.parameters[k], rel=1e-12)
    assert total_mass(b) == pytest.approx(80.0, rel=1e-12)
    assert [w.x_guess for w in b.wheels] == pytest.approx([s * w.x_guess for w in a.wheels])
    assert b.motors.stall_torque == pytest.approx(q * s * a.motors.stall_torque, rel=1e-6)
    assert b.drive.speed == pytest.approx(math.sqrt(s) * a.drive.speed, rel=1e-5)  # 6 digits
    # The no-load ground speed keeps its ratio to the drive speed.
    assert b.motors.no_load_speed * 0.2 / b.drive.speed == pytest.approx(
        a.motors.no_load_speed * 0.1 / a.drive.speed, rel=1e-5)
    sh = template("shrimp", "s", wheel_radius=0.05, mass=8.0)
    assert sh.parameters["k"] == pytest.approx(500.0 * (8.0 / 32.0) / 0.5, rel=1e-12)


@pytest.mark.parametrize("topology", ["four-wheel-bogie", "shrimp"])
def test_a_scaled_rover_needs_the_same_friction_on_the_scaled_course(topology):
    """The physical check of the scaling: twice the radius (and four times the mass) on the
    paper's bump written in wheel radii needs the same μ_req as the reference size,
    quasi-statically and at the Froude-scaled speed, at twice the abscissa. The reference
    bump in metres is another obstacle for the larger rover: it needs another μ_req."""
    out = {}
    for R, M in ((0.10, None), (0.20, 4 * TOPOLOGIES[topology])):
        rover = template(topology, "x", wheel_radius=R, mass=M)
        m = RoverModel(rover, load_terrain(BUMP_R, R))
        for sp in (0.0, rover.drive.speed):
            p = friction_profile(m, speed=sp, step=4e-3 * R / 0.1)
            out[R, sp > 0] = p.worst("optimal")[:2] + p.worst("equal")[:1]
    for dyn in (False, True):
        (a, xa, ea), (b, xb, eb) = out[0.10, dyn], out[0.20, dyn]
        assert b == pytest.approx(a, rel=2e-4) and eb == pytest.approx(ea, rel=2e-4)
        assert xb == pytest.approx(2 * xa, abs=2 * 4e-3)
    assert out[0.10, True][0] != pytest.approx(out[0.10, False][0], rel=1e-3)  # speed matters
    if topology == "four-wheel-bogie":  # docs/model.md §3.8
        assert out[0.10, False][0] == pytest.approx(0.33, abs=0.005)
        assert out[0.10, False][2] == pytest.approx(0.48, abs=0.005)
    big = template(topology, "x", wheel_radius=0.2)
    other = friction_profile(RoverModel(big, load_terrain(BUMP)), speed=0.0, step=8e-3)
    assert abs(other.worst("optimal")[0] / out[0.20, False][0] - 1) > 0.03


# ---- the complete description of docs/model.md §3.8 ------------------------------------------

def _docs_rover(tmp_path) -> Path:
    """The YAML block of docs/model.md §3.8, written to a file as a user would."""
    text = (ROOT / "docs" / "model.md").read_text()
    sec = text[text.index("### 3.8 Writing a rover"):text.index("## 4. Coordinates")]
    f = tmp_path / "small.yaml"
    f.write_text(re.search(r"```yaml\n(.*?)```", sec, re.S).group(1))
    return f


def test_the_documented_rover_uses_every_key(tmp_path):
    f = _docs_rover(tmp_path)
    d = read_yaml(f)
    assert set(d) == TOP_KEYS
    assert set(d["wheel"]) == {"radius", "mass", "inertia", "width", "grousers", "stiffness",
                               "damping"}
    assert set(d["wheels"][0]) == {"name", "centre", "carrier", "count", "x_guess"}
    assert set(d["springs"][0]) == {"name", "from", "to", "stiffness", "free_length",
                                    "initial_tension", "part"}
    assert set(d["springs"][0]["part"]) == {"max_extension", "max_compression", "max_force"}
    assert set(d["motors"]) == {"stall_torque", "no_load_speed", "loss_coefficient",
                                "friction_torque", "viscous_friction"}
    assert set(d["battery"]) == {"regen_efficiency", "housekeeping_power"}
    assert set(d["ground"]) == {"mu", "N_min", "max_slip"}
    assert set(d["drive"]) == {"speed", "top_speed", "kp", "ki"}
    assert set(d["checks"]) == {"same_track", "clearance_points", "transmission"}
    assert set(d["structure"]) == {"materials", "sections", "links", "joints"}
    pts = d["points"].values()
    assert any(isinstance(p, dict) for p in pts) and any(isinstance(p, list) and p[1] is None
                                                         for p in pts)
    assert main(["check", str(f)]) == 0


def test_the_documented_rover_needs_what_the_docs_say(tmp_path):
    """docs/model.md §3.8: μ_req 0.27 (optimal) and 0.38 (equal) over the reference bump, and
    at its drive speed torques within the motors' limits everywhere, with both controllers."""
    f = _docs_rover(tmp_path)
    p = friction_profile(RoverModel(load_rover(f), load_terrain(BUMP)), speed=0.0, step=4e-3)
    assert p.worst("optimal")[0] == pytest.approx(0.27, abs=0.005)
    assert p.worst("equal")[0] == pytest.approx(0.38, abs=0.01)
    assert main(["simulate", str(f), "--step", "0.02", "--out", str(tmp_path / "s"),
                 "--quiet"]) == 0
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert s["qp_feasible_everywhere"] is True and s["equal_feasible_everywhere"] is True


# ---- the root wheel's centre is the anchor point ----------------------------------------------

def test_defining_the_root_centre_says_it_is_the_anchor_point():
    d = yaml.safe_load(CEDRA.read_text())
    d["points"]["W1"] = ["P_m", "psi", [-0.35, 0]]
    with pytest.raises(ConfigError, match=r"points\.W1: W1 is the centre of the root wheel w1: "
                       r"the anchor point, placed on its wheel's path, that every other point "
                       r"is built from; do not define it"):
        rover_from_dict(d, "r.yaml")


def test_an_unknown_base_names_the_anchor_point():
    d = yaml.safe_load(CEDRA.read_text())
    d["points"]["P_m"] = ["O", "psi", ["l2", 0]]
    with pytest.raises(ConfigError, match=r"points\.P_m: refers to unknown point 'O'; points "
                       r"are built from the anchor point W1 \(the root wheel w1's centre\)"):
        rover_from_dict(d, "r.yaml")


def test_x_guess_is_an_absolute_abscissa():
    """Shifting every x_guess by the same amount changes nothing: only their differences
    (the rest spacing) lay out the route, and the rest pose is assembled from them."""
    d = yaml.safe_load(CEDRA.read_text())
    for w in d["wheels"]:
        w["x_guess"] += 0.7
    ma = RoverModel(load_rover(CEDRA), load_terrain(BUMP))
    mb = RoverModel(rover_from_dict(d, "r.yaml"), load_terrain(BUMP))
    ra, rb = ma.kin.route(ma.theta0), mb.kin.route(mb.theta0)
    assert np.allclose(ra, rb, atol=1e-12)
    ca, cb = ma.kin.assemble(ra[0], ma.theta0), mb.kin.assemble(rb[0], mb.theta0)
    assert np.allclose(ca, cb, atol=1e-10)
