import json

import pytest
import yaml

from rover_opt.cli import main

from .conftest import BUMP, CEDRA


def test_inspect_json_has_the_documented_keys(capsys):
    assert main(["inspect", str(CEDRA), "--x2", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["x"]) == 4 and out["x"][1] == pytest.approx(0.1)
    assert set(out["angles"]) == {"psi", "theta_b", "alpha", "beta", "gamma"}
    for k in ("M", "N", "W", "K"):
        assert isinstance(out[k], float)
    assert len(out["E"]) == 4
    assert len(out["contact"]["N_tau"]) == 4 and len(out["contact"]["N_tau"][0]) == 4
    assert len(out["contact"]["f_x"]) == 4
    tr = out["traction"]
    assert tr["feasible"] is True and len(tr["tau_qp"]) == 4 and len(tr["tau_equal"]) == 4
    # Equal torques: the same torque on every physical wheel (n = 1, 2, 2, 1).
    te = tr["tau_equal"]
    assert te[1] == pytest.approx(2 * te[0]) and te[3] == pytest.approx(te[0])


def test_inspect_lists_follow_the_number_of_wheels(tmp_path, capsys):
    from .conftest import cart_dict
    p = tmp_path / "cart.yaml"
    p.write_text(yaml.safe_dump(cart_dict()))
    assert main(["inspect", str(p), "--x2", "0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["x"]) == 2 and len(out["traction"]["tau_qp"]) == 2 and out["K"] is None


def test_simulate_inverse_writes_csv_and_figures(tmp_path, capsys):
    out = tmp_path / "inv"
    assert main(["simulate", str(CEDRA), "--out", str(out), "--step", "0.01", "--quiet"]) == 0
    for f in ("series.csv", "summary.json", "fig8.png", "rover.png"):
        assert (out / f).stat().st_size > 0
    import pandas as pd
    d = pd.read_csv(out / "series.csv")
    for col in ("t", "x_w1", "psi", "tau_qp_w4", "N_eq_w2", "use_qp_w1", "N_u2", "gW", "kK"):
        assert col in d
    # Never overwritten without --force; nothing is lost.
    before = (out / "series.csv").read_bytes()
    assert main(["simulate", str(CEDRA), "--out", str(out), "--step", "0.02", "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "series.csv").read_bytes() == before
    assert main(["simulate", str(CEDRA), "--out", str(out), "--step", "0.02", "--quiet",
                 "--force"]) == 0
    assert (out / "series.csv").read_bytes() != before
    assert not [p for p in tmp_path.iterdir() if "partial" in p.name]


def test_simulate_forward(tmp_path):
    out = tmp_path / "fwd"
    code = main(["simulate", str(CEDRA), "--mode", "forward", "--dt", "0.01", "--out", str(out),
                 "--quiet"])
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["reached_end"] and all(e["kind"] in ("slip", "lift-off") for e in s["events"])


def _edit(tmp_path, change):
    d = yaml.safe_load(CEDRA.read_text())
    change(d)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


BAD_ROVERS = [
    (lambda d: d.update(colour="red"), r"bad\.yaml: colour: unknown key"),
    (lambda d: d.pop("motors"), r"bad\.yaml: motors: missing"),
    (lambda d: d["parameters"].update(l5=-0.2), r"parameters\.l5: must be > 0"),
    (lambda d: d["parameters"].update(l9=float("nan")), r"parameters\.l9: must be a finite"),
    (lambda d: d["parameters"].update(l3="long"), r"parameters\.l3: must be a number"),
    (lambda d: d["points"].update(A=["P_a", "alpha", ["l5", "zz"]]), r"unknown parameter 'zz'"),
    (lambda d: d["wheels"][0].update(carrier="chassis"), r"wheels\[0\]\.carrier"),
    (lambda d: d["loops"].clear(), r"loops: 6 closure equations for 8 unknown"),
    (lambda d: d["ground"].update(mu=0), r"ground\.mu: must be > 0"),
]


@pytest.mark.parametrize("change,msg", BAD_ROVERS)
def test_bad_rover_is_a_one_line_error(tmp_path, capsys, change, msg):
    p = _edit(tmp_path, change)
    assert main(["inspect", str(p), "--x2", "0.0"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert pytest.importorskip("re").search(msg, err), err


BAD_TERRAINS = [
    ({"features": [{"type": "step", "height": 0.1, "width": 0.1}]}, r"features\[0\]\.type"),
    ({"features": [{"type": "bump", "height": 0.1}]}, r"features\[0\]\.width: missing"),
    ({"features": [{"type": "bump", "height": 0.1, "width": -1}]}, r"width: must be > 0"),
    ({"features": [{"type": "bump", "height": -0.1, "width": 0.1, "centre": 0}]},
     r"features: a wheel of radius 0\.1 m cannot follow the ground for x in \[-0\.0\d+, 0\.0\d+\]"),
    ({"feature": []}, r"feature: unknown key"),
]


@pytest.mark.parametrize("terrain,msg", BAD_TERRAINS)
def test_bad_terrain_is_a_one_line_error(tmp_path, capsys, terrain, msg):
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(terrain))
    assert main(["inspect", str(CEDRA), "--terrain", str(p), "--x2", "0.0"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "t.yaml" in err
    assert pytest.importorskip("re").search(msg, err), err


def test_missing_file_and_bad_arguments(capsys):
    assert main(["inspect", "nope.yaml", "--x2", "0"]) == 2
    assert "nope.yaml: <file>: file not found" in capsys.readouterr().err
    assert main(["inspect", str(CEDRA)]) == 2
    assert "--x2" in capsys.readouterr().err
    assert main(["simulate", str(CEDRA), "--terrain", str(BUMP), "--mode", "sideways"]) == 2


def test_unassemblable_design_names_file_loop_and_asked_position(tmp_path, capsys):
    p = _edit(tmp_path, lambda d: d["parameters"].update(l9=0.02))
    assert main(["inspect", str(p), "--x2", "0.0"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert f"{p}: linkage cannot be assembled at x_w2 = -1.7350 m" in err and "loop '" in err
    assert "to the asked 0.0000 m" in err
