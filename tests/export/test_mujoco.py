"""The 3D MuJoCo export against the planar model (docs/model.md §13): mass, flat statics,
closure, the differential, a validation run over the bump, and the commands."""

import json
import math

import numpy as np
import pytest
import yaml

from rover_opt import RoverModel, load_rover, load_terrain, rover_from_dict
from rover_opt.cli import main
from rover_opt.core.errors import ConfigError
from rover_opt.export.mjcf import FILLER_MASS, export_mujoco
from tests.common import ROOT

mujoco = pytest.importorskip("mujoco")

ROVERS = ["cedra", "rocker_bogie", "six_wheeler"]
FLAT = ROOT / "configs" / "flat.yaml"
BUMP = ROOT / "configs" / "bump.yaml"


def _model(name: str, terrain=FLAT) -> RoverModel:
    return RoverModel(load_rover(ROOT / "configs" / f"{name}.yaml"), load_terrain(terrain))


def _description_mass(model: RoverModel) -> float:
    R = model.rover
    p = R.parameters
    return sum(p[b.mass] for b in R.bodies) + p[R.wheel_mass] * sum(w.count for w in R.wheels)


@pytest.mark.parametrize("name", ROVERS)
def test_export_loads_with_every_physical_wheel_and_the_description_mass(name):
    model = _model(name, BUMP)
    ex = export_mujoco(model)
    m = mujoco.MjModel.from_xml_string(ex.xml)
    assert m.nu == len(ex.wheels) == sum(w.count for w in model.rover.wheels)
    # The fillers of massless links are taken off the heaviest body: the total is exact.
    assert float(m.body_mass.sum()) == pytest.approx(_description_mass(model), rel=1e-12)
    assert ex.filler_mass > 0 and ex.filler_mass == pytest.approx(
        FILLER_MASS * round(ex.filler_mass / FILLER_MASS))
    # Every wheel of a pair is the description's per-physical-wheel mass and inertia.
    for w in ex.wheels:
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, w.body)
        assert m.body_mass[b] == model.rover.parameters["m_wheel"]
        assert m.body_inertia[b][1] == model.rover.parameters["I_wheel"]
    # At the start pose (every joint zero) the sites are the planar points and loops close.
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    P = model.kin.positions(ex.c_start, model.theta0)
    for i in range(m.nsite):
        n = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i)
        base = n.removesuffix("_left").removesuffix("_right")
        side = n[len(base):]
        if base.startswith("centre_"):  # a physical wheel's centre: its planar wheel's
            base = next(w.centre for w in model.rover.wheels if w.name == base[7:])
        if base in P:
            assert d.site_xpos[i][[0, 2]] == pytest.approx(P[base], abs=1e-9), n
            if side:
                assert abs(d.site_xpos[i][1]) == pytest.approx(ex.track / 2)


@pytest.mark.parametrize("name", ROVERS)
def test_flat_ground_wheel_loads_are_the_planar_statics(name):
    from rover_opt.export.mujoco_run import static_loads

    N_mj, N_pl, weight, ex = static_loads(_model(name))
    # Each physical wheel within 1 % of the weight (measured: below 0.05 %).
    assert np.max(np.abs(N_mj - N_pl)) / weight < 0.01
    assert N_mj.sum() == pytest.approx(weight, rel=1e-3)
    # The two wheels of a pair carry the same load (the export is symmetric).
    for w in ex.wheels:
        if w.side == "left":
            k = ex.wheels.index(w)
            other = next(i for i, v in enumerate(ex.wheels)
                         if v.planar == w.planar and v.side == "right")
            assert N_mj[k] == pytest.approx(N_mj[other], rel=1e-6)


def test_the_differential_keeps_the_body_at_the_rockers_mean_pitch():
    """Blocks under the left front wheel and under the right bogie make the two rockers swing
    opposite ways; the (soft) equality q_left = −q_right, which puts the body at their mean
    pitch, gives by less than 1 % of that swing."""
    from dataclasses import replace

    from rover_opt.export.mujoco_run import Rig

    model = _model("rocker_bogie")
    ex = export_mujoco(model)
    P = model.kin.positions(ex.c_start, model.theta0)
    y = ex.track / 2
    blocks = [f'<geom type="box" pos="{P["W3"][0]} {y} 0.02" size="0.12 0.1 0.02" '
              'contype="0" conaffinity="1"/>',
              f'<geom type="box" pos="{(P["W1"][0] + P["W2"][0]) / 2} {-y} 0.02" '
              'size="0.35 0.1 0.02" contype="0" conaffinity="1"/>']
    xml = ex.xml.replace('<body name="body"', "\n".join(blocks) + '\n<body name="body"', 1)
    rig = Rig(mujoco, model, replace(ex, xml=xml))
    m, d = rig.m, rig.d
    d.qpos[rig.qadr["root_z"]] = 0.06  # dropped from above the blocks
    for _ in range(int(1.5 / m.opt.timestep)):
        rig.command(-2.0 * d.qvel[rig.spin_v])
        mujoco.mj_step(m, d)
    assert np.abs(d.qvel).max() < 1e-4  # settled
    jl, jr = ex.differential
    ql, qr = d.qpos[rig.qadr[jl]], d.qpos[rig.qadr[jr]]  # rockers relative to the body
    body = d.qpos[rig.qadr["root_pitch"]]
    left, right = body + ql, body + qr                    # and absolute
    assert abs(left - right) > math.radians(5.0)          # measured 8.4°
    assert 0.5 * (left + right) == pytest.approx(body, abs=0.01 * abs(left - right))


def test_a_heavy_body_on_a_sided_link_keeps_the_total_mass():
    """The fillers come off the heaviest body even when it is split between two sides."""
    d = yaml.safe_load((ROOT / "configs" / "cedra.yaml").read_text())
    d["points"]["C_bogie"] = ["P_m", "theta_b", [0.0, -0.02]]
    d["bodies"]["bogie"] = {"angle": "theta_b", "mass": 50.0, "inertia": 0.5, "com": "C_bogie"}
    model = RoverModel(rover_from_dict(d, "heavy.yaml"), load_terrain(FLAT))
    ex = export_mujoco(model)
    m = mujoco.MjModel.from_xml_string(ex.xml)
    assert float(m.body_mass.sum()) == pytest.approx(82.0, rel=1e-12) == ex.total_mass
    left = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "theta_b_left")
    assert m.body_mass[left] == pytest.approx(25.0 - ex.filler_mass / 2, rel=1e-12)


UNPLACEABLE = [
    ("cedra", 1, 3, r"wheels\[1\]\.count: export-mujoco: w2 stands for 3 physical wheels"),
    ("rocker_bogie", 2, 1, r"wheels\[2\]\.count: export-mujoco: w3 is on the rockers of the "
     r"differential"),
    ("cedra", 1, 1, r"wheels\[1\]\.count: export-mujoco: w2 is one wheel on the link of "
     r"theta_b, which is one per side"),
]


@pytest.mark.parametrize("name,wheel,count,msg", UNPLACEABLE)
def test_a_description_the_export_cannot_place_is_a_clear_error(name, wheel, count, msg):
    d = yaml.safe_load((ROOT / "configs" / f"{name}.yaml").read_text())
    d["wheels"][wheel]["count"] = count
    model = RoverModel(rover_from_dict(d, "bad.yaml"), load_terrain(FLAT))
    with pytest.raises(ConfigError, match=r"bad\.yaml: " + msg):
        export_mujoco(model)


BAD_THREE_D = [
    ({"track": -0.5}, r"three_d\.track: must be"),
    ({"track": "wide"}, r"three_d\.track: must be a number"),
    ({"differential": "nowhere"}, r"three_d\.differential: unknown point 'nowhere'"),
    ({"differential": "B"}, r"three_d\.differential: B must be a point of the root body"),
    ({"width": 1}, r"three_d\.width: unknown key"),
]


@pytest.mark.parametrize("three_d,msg", BAD_THREE_D)
def test_bad_three_d_section_is_a_one_line_error(three_d, msg):
    d = yaml.safe_load((ROOT / "configs" / "cedra.yaml").read_text())
    d["three_d"] = three_d
    with pytest.raises(ConfigError, match=msg):
        rover_from_dict(d, "r.yaml")


@pytest.mark.slow
def test_validation_run_of_the_reference_crossing(tmp_path):
    """CEDRA over the bump at 0.2 m/s with the traction QP's torques (the issue's check)."""
    from rover_opt.export.mujoco_run import validate_mujoco, write_validation

    model = _model("cedra", BUMP)
    run = validate_mujoco(model)
    s = run.summary
    assert s["reached_end"] and s["planar_qp_feasible_everywhere"]
    e = s["normal_force_error_pct_of_weight"]
    assert e["p90"] <= 2.0 and e["median"] <= 0.5  # measured 0.38 and 0.07
    assert s["static_error_pct_of_weight"] < 1.0
    assert s["closure_error_max_m"] < 1e-3     # measured 0.43 mm
    assert s["pitch_error_max_deg"] < 0.5
    assert s["slip_speed_p99_m_s"] <= 5e-3      # measured 2.9 mm/s; the maximum is 8.8 mm/s
    assert s["max_slip_speed_m_s"] < 0.02
    assert abs(s["speed_error_max_m_s"]) < 0.05
    folder = write_validation(run, model, tmp_path / "v")
    saved = json.loads((folder / "summary.json").read_text())
    assert saved["normal_force_error_pct_of_weight"] == e
    assert {"series.csv", "planar.csv", "validation.png", "model.xml", "frames.npz",
            "rover.yaml"} <= {f.name for f in folder.iterdir()}
    # The series are the summary's: the p90 recomputed from series.csv.
    import pandas as pd
    ser = pd.read_csv(folder / "series.csv")
    err = np.concatenate([np.abs(ser[f"N_mj_{w.body}"] - ser[f"N_pl_{w.body}"])
                          for w in run.export.wheels]) / (s["total_mass_kg"] * 9.81) * 100
    assert np.percentile(err, 90) == pytest.approx(e["p90"], rel=1e-9)
    # The animation of that run: MuJoCo over the planar poses.
    gif = tmp_path / "crossing.gif"
    assert main(["animate", str(folder), "--out", str(gif), "--fps", "1"]) == 0
    from PIL import Image
    with Image.open(gif) as im:
        assert im.n_frames >= 10


def test_export_command_writes_a_model_that_loads_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "rb.xml"
    args = ["export-mujoco", str(ROOT / "configs" / "rocker_bogie.yaml"), "--terrain",
            str(BUMP), "--out", str(out)]
    assert main(args) == 0
    assert "loads in MuJoCo" in capsys.readouterr().out
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.neq == 1 and m.nu == 6
    before = out.read_bytes()
    assert main(args) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert main(args + ["--force", "--track", "0.8"]) == 0


@pytest.mark.parametrize("extra,msg", [
    (["--mu", "-1"], r"--mu"),
    (["--mu", "nan"], r"--mu"),
    (["--track", "0"], r"--track"),
    (["--out", "model.txt"], r"--out: must be a \.xml file"),
])
def test_export_command_bad_flags_are_one_line_errors(tmp_path, capsys, monkeypatch, extra, msg):
    monkeypatch.chdir(tmp_path)
    args = ["export-mujoco", str(ROOT / "configs" / "cedra.yaml"), "--out", "m.xml"] + extra
    assert main(args) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert __import__("re").search(msg, err), err


def test_without_mujoco_the_commands_say_how_to_install_it(tmp_path, capsys, monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now fails
    assert main(["validate-mujoco", str(ROOT / "configs" / "cedra.yaml"), "--out",
                 str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err
    assert "needs the mujoco package: pip install" in err and "Traceback" not in err
    assert not (tmp_path / "v").exists()


def test_animate_a_rover_and_refuse_bad_sources(tmp_path, capsys):
    gif = tmp_path / "c.gif"
    assert main(["animate", str(ROOT / "configs" / "cedra.yaml"), "--terrain", str(FLAT),
                 "--out", str(gif), "--fps", "2"]) == 0
    from PIL import Image
    with Image.open(gif) as im:
        assert im.n_frames == 10  # 1 m of flat route at 0.2 m/s, 2 frames per second
    assert main(["animate", str(tmp_path), "--out", str(tmp_path / "x.gif")]) == 2
    assert "neither a validate-mujoco run" in capsys.readouterr().err
    assert main(["animate", str(ROOT / "configs" / "cedra.yaml"), "--out",
                 str(tmp_path / "x.png")]) == 2
    assert "must be a .gif file" in capsys.readouterr().err
    assert main(["animate", str(ROOT / "configs" / "cedra.yaml"), "--render", "--out",
                 str(tmp_path / "y.gif")]) == 2
    assert "only a validate-mujoco run can be rendered" in capsys.readouterr().err
    assert not (tmp_path / "x.gif").exists() and not (tmp_path / "y.gif").exists()


def test_validate_refuses_speeds_it_cannot_drive_or_would_take_hours(tmp_path, capsys):
    rover = str(ROOT / "configs" / "cedra.yaml")
    assert main(["validate-mujoco", rover, "--speed", "0.001", "--out", str(tmp_path / "a")]) == 2
    assert "at most 120 s of MuJoCo time" in capsys.readouterr().err
    assert main(["validate-mujoco", rover, "--speed", "3", "--out", str(tmp_path / "b")]) == 2
    assert "above the rover's top speed" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def _fake_run(folder, model, **change):
    """A validate-mujoco folder with hand-made frames (what animate reads)."""
    from rover_opt.analysis.simulate import build_route
    from rover_opt.export.mujoco_run import planar_frames

    folder.mkdir()
    th = model.theta0
    rt = build_route(model, th, step=5e-2)
    sig = np.linspace(0, rt.sigma[-1], 4)
    fr = planar_frames(model, th, rt, sig)
    names = list(fr["planar_points"])
    fr.update({"t": sig / 0.2, "sigma": sig, "qpos": np.zeros((4, 3)),
               "sites": fr["planar_pos"], "site_names": np.array(names)})
    fr.update({k: v(fr) if callable(v) else v for k, v in change.items()})
    np.savez(folder / "frames.npz", **fr)
    (folder / "rover.yaml").write_text(yaml.safe_dump(model.rover.to_dict()))
    (folder / "summary.json").write_text(json.dumps({"rover": "cedra", "terrain": "flat",
                                                     "speed_m_s": 0.2}))


@pytest.mark.parametrize("how,msg", [
    ("truncate", r"frames\.npz: <file>: cannot be read"),
    ("nan", r"frames\.npz: sites: must hold finite numbers"),
    ("short_t", r"frames\.npz: sigma: has 4 frames, t has 2"),
    ("reversed_t", r"frames\.npz: t: times must increase"),
])
def test_animate_refuses_a_damaged_run_folder(tmp_path, capsys, how, msg):
    model = _model("cedra")
    change = {"nan": {"sites": lambda fr: np.full_like(fr["sites"], np.nan)},
              "short_t": {"t": np.array([0., 1.])},
              "reversed_t": {"t": np.array([3., 2., 1., 0.])}}.get(how, {})
    run = tmp_path / "run"
    _fake_run(run, model, **change)
    if how == "truncate":
        f = run / "frames.npz"
        f.write_bytes(f.read_bytes()[:500])
    assert main(["animate", str(run), "--out", str(tmp_path / "a.gif")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and __import__("re").search(msg, err), err
    assert not (tmp_path / "a.gif").exists()
    # The undamaged folder animates (the frames as recorded).
    if how == "nan":
        good = tmp_path / "good"
        _fake_run(good, model)
        assert main(["animate", str(good), "--out", str(tmp_path / "g.gif")]) == 0
