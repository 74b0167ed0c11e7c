import json
import re

import pytest
import yaml

from rover_opt import load_rover
from rover_opt.cli import main
from tests.common import ROOT

ENERGY = ROOT / "studies" / "cedra_energy.yaml"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "energy"
    code = main(["study", str(ENERGY), "--quick", "--out", str(out), "--quiet"])
    return code, out


def test_quick_energy_study_is_optimal_and_verified(quick_run):
    code, out = quick_run
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "optimal" and s["solver_status"] == "Solve_Succeeded"
    for k in ("objective", "solve_seconds"):
        assert isinstance(s[k], float)
    metrics = ("energy_J", "peak_torque_Nm", "cg_straightness_m", "min_normal_margin_N",
               "max_friction_use", "min_clearance_m", "mu_required_optimal",
               "mu_required_equal")
    for side in ("initial", "optimized"):
        assert set(metrics) <= set(s[side])
        m = s[side]
        # The QP's torques are some torques: the least friction any torques need is no more
        # than what they use; equal torques are among all torques.
        assert m["mu_required_optimal"] <= 0.6 * m["max_friction_use"] + 1e-9
        assert m["mu_required_optimal"] <= m["mu_required_equal"] + 1e-12
    assert s["verification_states"] >= 10 * s["nodes"]
    # The re-run (not the NLP) says the design is better and within every limit.
    assert s["optimized"]["energy_J"] < 0.8 * s["initial"]["energy_J"]
    assert s["optimized"]["min_normal_margin_N"] >= 0
    assert s["optimized"]["max_friction_use"] <= 1 + 1e-9
    assert s["verification_violations"] == []
    # The NLP's node energy and the fine re-run agree to discretization accuracy.
    assert s["nlp_objectives_at_nodes"]["energy"] == pytest.approx(s["optimized"]["energy_J"],
                                                                   rel=0.1)
    for f in ("study.yaml", "design.yaml", "metrics.csv", "rovers.png", "histories.png",
              "cg.png", "series_optimized.csv"):
        assert (out / f).stat().st_size > 0


def test_optimized_design_loads_back_as_a_rover_config(quick_run, capsys):
    _, out = quick_run
    rover = load_rover(out / "design.yaml")
    s = json.loads((out / "summary.json").read_text())
    for k, v in s["design"].items():
        assert rover.parameters[k] == pytest.approx(v)
    capsys.readouterr()
    assert main(["inspect", str(out / "design.yaml"), "--x2", "0.0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["traction"]["feasible"] is True


def test_existing_run_folder_is_not_overwritten(quick_run, capsys):
    _, out = quick_run
    before = (out / "summary.json").read_bytes()
    assert main(["study", str(ENERGY), "--quick", "--out", str(out), "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "summary.json").read_bytes() == before


def test_interrupted_run_leaves_no_folder(tmp_path, monkeypatch):
    import rover_opt.plots.report as report

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "study_figures", boom)
    out = tmp_path / "run"
    assert main(["study", str(ENERGY), "--quick", "--out", str(out), "--quiet"]) == 130
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def _study(tmp_path, change):
    d = yaml.safe_load(ENERGY.read_text())
    d["rover"] = str(ROOT / "configs" / "cedra.yaml")
    d["terrain"] = str(ROOT / "configs" / "bump.yaml")
    change(d)
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


def test_infeasible_study_exits_nonzero_with_binding_constraints(tmp_path, capsys):
    # The bogie pivot cannot rise 0.3 m above the ground within these bounds.
    def change(d):
        d["constraints"].update(clearance={"min": 0.3})
        d["quick"]["max_iter"] = 60  # out of iterations is as good a failure as proved infeasible

    p = _study(tmp_path, change)
    out = tmp_path / "run"
    assert main(["study", str(p), "--quick", "--out", str(out), "--quiet"]) == 1
    s = json.loads((out / "summary.json").read_text())
    # Ipopt either proves it infeasible or runs out of iterations: never a design reported.
    assert s["status"] in ("infeasible", "not_converged")
    assert any(b.startswith("clearance P_m") for b in s["binding_constraints"])
    err = capsys.readouterr().err
    assert f"not reported as optimal: Ipopt: {s['solver_status']}; clearance P_m" in err


BAD = [
    (lambda d: d["design"].update(l3={"lower": 0.6, "upper": 0.4}),
     r"design\.l3\.lower: lower bound 0\.6 is above upper 0\.4"),
    (lambda d: d.update(objective="speed"), r"objective\.speed: unknown objective"),
    (lambda d: d.update(objective={"energy": 1, "comfort": 2}), r"objective\.comfort"),
    (lambda d: d["constraints"].update(tip_over={"min": 1}), r"constraints\.tip_over: unknown"),
    (lambda d: d["design"].update(l16={"lower": 0.1, "upper": 0.2}),
     r"design\.l16: not a parameter of rover 'cedra'"),
    (lambda d: d["design"].update(l1={"lower": 0.2, "upper": 0.3}),
     r"design\.l1\.initial: 0\.15 is outside"),
    (lambda d: d.update(nodes="many"), r"nodes: must be a number"),
    (lambda d: d["constraints"].update(clearance={"minimum": 0.1}),
     r"constraints\.clearance\.minimum: unknown key"),
    (lambda d: d["constraints"].update(structure={"safety_factor": 2.0}),
     r"constraints\.structure: the rover 'cedra' has no structure: block"),
    (lambda d: d["constraints"].update(structure={"safety_factor": 0.5}),
     r"constraints\.structure\.safety_factor: must be in \[1, 100\]"),
    (lambda d: d["constraints"].update(structure={}),
     r"constraints\.structure\.safety_factor: give the safety factor"),
    (lambda d: d["constraints"].update(spring_part={"share": 1.5}),
     r"constraints\.spring_part\.share: must be > 0 and <= 1"),
    (lambda d: d["constraints"].update(spring_part={"share": float("nan")}),
     r"constraints\.spring_part\.share"),
    (lambda d: d["constraints"].update(mass={"max": -3}),
     r"constraints\.mass\.max: must be > 0"),
    (lambda d: d["constraints"].update(mass={"max": "heavy"}),
     r"constraints\.mass\.max: must be a number"),
    (lambda d: d.update(objective={"battery_energy": -1}),
     r"objective\.battery_energy: must be in \[0, 1e\+06\], got -1"),
]


@pytest.mark.parametrize("change,msg", BAD)
def test_bad_study_is_a_one_line_error(tmp_path, capsys, change, msg):
    p = _study(tmp_path, change)
    assert main(["study", str(p), "--quick", "--out", str(tmp_path / "run"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(msg, err), err
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cedra_peak_torque", "cedra_cg_straightness"])
def test_shipped_studies_run_quick(tmp_path, name):
    out = tmp_path / name
    assert main(["study", str(ROOT / "studies" / f"{name}.yaml"), "--quick", "--out", str(out),
                 "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    key = {"cedra_peak_torque": "peak_torque_Nm", "cedra_cg_straightness": "cg_straightness_m"}
    assert s["optimized"][key[name]] < s["initial"][key[name]]


def test_rocker_bogie_study_runs_on_the_same_machinery(tmp_path):
    """The second topology is only a description: its study solves and verifies too."""
    out = tmp_path / "rb"
    assert main(["study", str(ROOT / "studies" / "rocker_bogie_energy.yaml"), "--quick",
                 "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "optimal"
    assert s["optimized"]["energy_J"] < s["initial"]["energy_J"]
    assert len(load_rover(out / "design.yaml").wheels) == 3


def test_fingerprint_follows_what_a_study_computes_not_how_it_is_written(tmp_path):
    from rover_opt.design.study import load_study, study_fingerprint

    def fp(change, rover_change=None):
        d = yaml.safe_load(ENERGY.read_text())
        r = yaml.safe_load((ROOT / "configs" / "cedra.yaml").read_text())
        if rover_change:
            rover_change(r)
        (tmp_path / "r.yaml").write_text(yaml.safe_dump(r))
        d["rover"] = str(tmp_path / "r.yaml")
        d["terrain"] = str(ROOT / "configs" / "bump.yaml")
        change(d)
        (tmp_path / "s.yaml").write_text(yaml.safe_dump(d))
        return study_fingerprint(*load_study(tmp_path / "s.yaml"))

    ref = fp(lambda d: None)
    # The same computation, written otherwise: the same fingerprint.
    assert fp(lambda d: d.update(name="renamed", description="other words")) == ref
    assert fp(lambda d: d["constraints"].update(rates={})) == ref          # default spelled out
    assert fp(lambda d: d["constraints"].update(rates={"factor": 3.0})) == ref
    assert fp(lambda d: d.update(route_margin=0.15)) == ref
    assert fp(lambda d: None, lambda r: r.update(name="cedra2")) == ref
    # Compiled callbacks or not: the same numbers.
    assert fp(lambda d: d.setdefault("solver", {}).update(compile=True)) == ref
    assert fp(lambda d: d.setdefault("solver", {}).update(compile=False)) == ref
    # A different computation: a different fingerprint.
    assert fp(lambda d: d["constraints"].update(clearance={"min": 0.03})) != ref
    assert fp(lambda d: d.update(route_margin=0.2)) != ref
    assert fp(lambda d: None, lambda r: r["parameters"].update(m_body=21.0)) != ref
