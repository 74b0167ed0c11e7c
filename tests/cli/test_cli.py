import json

import pytest
import yaml

from rover_opt.cli import main
from tests.common import BUMP, CEDRA, ROOT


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
    assert list(out["joints"]) == ["P_m", "P_a", "P_b", "A", "B", "W1", "W2", "W3", "W4"]
    assert set(out["joints"]["B"]) == {"x", "y"}


def test_inspect_lists_follow_the_number_of_wheels(tmp_path, capsys):
    from tests.common import cart_dict
    p = tmp_path / "cart.yaml"
    p.write_text(yaml.safe_dump(cart_dict()))
    assert main(["inspect", str(p), "--x2", "0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["x"]) == 2 and len(out["traction"]["tau_qp"]) == 2 and out["K"] is None
    assert list(out["joints"]) == ["R", "F"]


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
    ({"features": [{"type": "cliff", "height": 0.1, "width": 0.1}]}, r"features\[0\]\.type"),
    ({"features": [{"type": "bump", "height": 0.1}]}, r"features\[0\]\.width: missing"),
    ({"features": [{"type": "bump", "height": 0.1, "width": -1}]}, r"width: must be > 0"),
    ({"features": [{"type": "step", "height": 0.05, "at": 0, "corner_radius": 0.06}]},
     r"features\[0\]\.corner_radius: must be <= \|height\|"),
    ({"features": [{"type": "rough", "from": 0, "to": 1, "seed": 1, "class": "Z"}]},
     r"features\[0\]\.class: unknown ISO 8608 class 'Z'; allowed: A, B, C, D, E, F, G, H"),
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


def test_help_lists_exit_codes_and_defaults(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for code in ("0", "1", "2", "3", "4", "130"):
        assert f"\n  {code:<5}" in out, code
    assert main(["simulate", "--help"]) == 0
    out = capsys.readouterr().out
    assert "(default: 0.001)" in out and "(default: inverse)" in out and "exit codes:" in out
    # Every option of every command says what it is.
    from rover_opt.cli import build_parser
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, sp in sub.choices.items():
        for act in sp._actions:
            if act.option_strings and act.dest not in ("help", "debug"):
                assert act.help, f"{name} {act.option_strings}"


def test_version_and_plain_usage(capsys):
    from rover_opt import __version__
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"rover-opt {__version__}"
    assert main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: rover-opt") and "study" in out and "pareto" in out


def test_a_solver_failure_is_exit_3(monkeypatch, capsys):
    from rover_opt.core.errors import SolverError
    from rover_opt.rover.traction import TractionController

    def fail(*a, **k):
        raise SolverError("traction QP solver failed: QP_INFEASIBLE")

    monkeypatch.setattr(TractionController, "solve", fail)
    assert main(["inspect", str(CEDRA), "--x2", "0.1"]) == 3
    err = capsys.readouterr().err
    assert err.strip() == "rover-opt: solver failure: traction QP solver failed: QP_INFEASIBLE"


def test_an_internal_error_is_one_line_and_exit_4(monkeypatch, capsys):
    import rover_opt.cli.commands as commands

    def bug(*a, **k):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(commands, "inspect_state", bug)  # the library call the command makes
    assert main(["inspect", str(CEDRA), "--x2", "0.1"]) == 4
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "internal error: ZeroDivisionError: float division by zero" in err
    assert main(["inspect", str(CEDRA), "--x2", "0.1", "--debug"]) == 4
    assert "Traceback" in capsys.readouterr().err


BAD_FLAGS = [
    (["inspect", str(CEDRA), "--x2", "nan"], r"inspect: argument --x-ref/--x2: must be a finite"),
    (["inspect", str(CEDRA), "--x2", "inf"], r"argument --x-ref/--x2: must be a finite"),
    (["inspect", str(CEDRA), "--x2", "100"],
     r"--x-ref: 100 m is outside the route \[-1\.735, 1\.385\] m of the reference wheel w2"),
    (["inspect", str(CEDRA), "--x2", "-1e3"], r"--x-ref: -1000 m is outside the route"),
    (["inspect", str(CEDRA), "--x2", "0", "--u", "nan"], r"argument --u: must be a finite"),
    (["inspect", str(CEDRA), "--x2", "0", "--u", "1e300"],
     r"argument --u: must be in \[-100, 100\] \(m/s\), got 1e300"),
    (["simulate", str(CEDRA), "--step", "0"], r"argument --step: must be in \[1e-06, 1\]"),
    (["simulate", str(CEDRA), "--step", "-1"], r"argument --step: must be in \[1e-06, 1\]"),
    (["simulate", str(CEDRA), "--step", "1e-308"], r"argument --step: must be in \[1e-06, 1\]"),
    (["simulate", str(CEDRA), "--step", "1e-5"],
     r"--step: 1e-05 m gives 3\.12e\+05 states over the 3\.120 m route; at most 200000"),
    (["simulate", str(CEDRA), "--mode", "forward", "--dt", "1e-5"], r"--dt: 1e-05 s gives more"),
    (["inspect", str(CEDRA), "--x2", "-inf"], r"argument --x-ref/--x2: must be a finite"),
    (["simulate", str(CEDRA), "--out", ""], r"argument --out: must not be empty"),
    (["draw", str(CEDRA), "--out", ""], r"argument --out: must not be empty"),
    (["draw", str(CEDRA), "--out", "x.txt"], r"--out: must be a \.png file, got x\.txt"),
    (["pareto", str(ROOT / "studies" / "cedra_energy.yaml"), "--scheduler", "tcp://x:1"],
     r"--scheduler: goes with --executor dask"),
    (["inspect", str(CEDRA), "--x2", "x" * 100_000], r"must be a number \(m\), got 'xxxxx"),
    (["simulate", str(CEDRA), "--speed", "0"], r"argument --speed: must be in \(0, 100\]"),
    (["speed-limit", str(CEDRA), "--step", "0"], r"argument --step: must be in \[1e-06, 1\]"),
    (["inspect", str(CEDRA)], r"inspect: the following arguments are required: --x-ref/--x2"),
    (["frobnicate"], r"argument COMMAND: invalid choice: 'frobnicate'"),
]


@pytest.mark.parametrize("argv,msg", BAD_FLAGS)
def test_bad_flags_are_one_line_errors(capsys, argv, msg):
    import re
    t0 = __import__("time").perf_counter()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("rover-opt: error: "), err
    assert re.search(msg, err), err
    assert __import__("time").perf_counter() - t0 < 5  # refused, not walked to
