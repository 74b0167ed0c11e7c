"""The topology comparison: equal masses, compare files, scoring, and the quasi-static march
through a reference wheel's dead points."""

import dataclasses
import json
import math

import numpy as np
import pandas as pd
import pytest
import yaml

from rover_opt import RoverModel, load_rover
from rover_opt.analysis.climb import step_need
from rover_opt.analysis.friction import friction_profile
from rover_opt.cli import main
from rover_opt.core.errors import AssemblyError, ConfigError
from rover_opt.design.compare import Normalization, load_compare, normalize_rover, total_mass
from rover_opt.ground.features import Step
from rover_opt.ground.terrain import Terrain
from tests.common import ROOT

ROVERS = {n: ROOT / "configs" / f"{n}.yaml" for n in ("cedra", "rocker_bogie", "six_wheeler")}


def test_total_mass_counts_every_physical_wheel():
    cedra = load_rover(ROVERS["cedra"])
    p = cedra.parameters
    # body + fork + 6 physical wheels (counts 1, 2, 2, 1), by hand from the description.
    assert total_mass(cedra) == pytest.approx(p["m_body"] + p["m_fork"] + 6 * p["m_wheel"],
                                              rel=1e-15)


@pytest.mark.parametrize("target", [32.0, 40.0, 25.5])
def test_normalized_rovers_weigh_the_same(target):
    norm = Normalization(total_mass=target, wheel_radius=0.12)
    masses = []
    for path in ROVERS.values():
        r = normalize_rover(load_rover(path), norm, "cmp.yaml")
        masses.append(total_mass(r))
        assert r.parameters[r.wheel_radius] == 0.12
        # Only the body mass made up the difference: the wheels are as described.
        assert r.parameters["m_wheel"] == load_rover(path).parameters["m_wheel"]
    assert masses == pytest.approx([target] * 3, rel=1e-12)


def test_the_shipped_comparison_is_fair():
    c = load_compare(ROOT / "studies" / "compare_topologies.yaml", quick=True)
    info = c.rovers
    assert set(info) == {"cedra", "rocker_bogie", "six_wheeler"}
    assert [v["total_mass_kg"] for v in info.values()] == pytest.approx([32.0] * 3, rel=1e-12)
    assert {v["wheel_radius_m"] for v in info.values()} == {0.10}
    assert {v["physical_wheels"] for v in info.values()} == {6}
    assert len({json.dumps(v["motors"]) for v in info.values()}) == 1
    # Each rover once per objective, every one on the same course.
    assert sorted((r.rover, r.design) for r in c.runs) == sorted(
        (rv, o) for rv in info for o in ("energy", "friction_required"))
    for r in c.runs:
        st = yaml.safe_load(c.files[r.file].split("\n", 1)[1])
        assert [t["file"] for t in st["terrains"]] == [
            str(ROOT / "configs" / "bump.yaml"), str(ROOT / "configs" / "step_low.yaml")]
        assert st["aggregate"] == {"energy": "sum", "friction_required": "worst"}[r.design]
        assert st["objective"] == r.design and st["nodes"] == 40


def test_the_shipped_sand_comparison_optimizes_on_sand():
    """Each topology at its own optimum on the sand bump, for the soil's energy and for the
    deepest rut: soil objectives in derived studies."""
    c = load_compare(ROOT / "studies" / "compare_topologies_sand.yaml", quick=True)
    assert [v["total_mass_kg"] for v in c.rovers.values()] == pytest.approx([32.0] * 3)
    assert sorted((r.rover, r.design) for r in c.runs) == sorted(
        (rv, o) for rv in c.rovers for o in ("energy", "sinkage"))
    for r in c.runs:
        st = yaml.safe_load(c.files[r.file].split("\n", 1)[1])
        assert st["terrain"] == str(ROOT / "configs" / "sand_bump.yaml")
    assert c.soil is not None


def _compare(tmp_path, body: str):
    f = tmp_path / "cmp.yaml"
    f.write_text(body.replace("STUDIES", str(ROOT / "studies")))
    return f


GOOD = """name: cmp
studies: [STUDIES/rocker_bogie_energy.yaml, STUDIES/six_wheeler_energy.yaml]
objectives: [energy]
"""


@pytest.mark.parametrize("extra,match", [
    ("normalize: {total_mass: 1.0}", r"normalize.total_mass: rover 'rocker_bogie' .* would "
     r"need m_body = -"),
    ("normalize: {total_mass: 32, mass: m_fork}", r"normalize.mass: rover 'rocker_bogie' .* "
     r"has no parameter 'm_fork'"),
    ("normalize: {total_mass: 32, mass: l1}", r"normalize.mass: the total mass of rover "
     r"'rocker_bogie' .* does not depend on l1"),
    ("normalize: {total_mass: nan}", r"normalize.total_mass: must be"),
    ("normalize: {wheel_radius: -0.1}", r"normalize.wheel_radius: must be > 0"),
    ("normalize: {}", r"normalize: give total_mass and/or wheel_radius"),
    ("normalize: {mass: m_body}", r"normalize.mass: goes with total_mass"),
    ("objectives: [speed]", r"objectives.speed: unknown objective; allowed: energy"),
    ("objectives: {}", r"objectives: lists no objective"),
    ("common: {design: {}}", r"common.design: unknown key; allowed: aggregate, constraints"),
    ("common: {nodes: 2}", r"cmp.yaml: studies\[0\] \(rocker_bogie_energy.yaml, objective "
     r"energy\): nodes: must be an integer in \[5, 1000\], got 2"),
    ("common: {aggregate: worst}", r"studies\[0\] .*: aggregate: goes with terrains"),
    ("draw_on: step", r"draw_on: 'step' is not a terrain of rocker_bogie_energy.yaml as run "
     r"here; its terrains: bump"),
    ("draw_on: [1]", r"draw_on: must be the name of a terrain"),
    ("climb: {mu: -1}", r"climb.mu: must be > 0"),
    ("climb: {tol: 0}", r"climb.tol: must be"),
    ("climb: {speed: 1, height: 3}", r"climb.height: unknown key"),
    ("colour: red", r"colour: unknown key"),
    ("objectives: [energy, energy]", r"objectives\[1\]: energy is listed twice"),
    ("objectives: [energy, {a: 1}]", r"objectives\[1\]: must be an objective name"),
    ("objectives: {energy: {nodes: 50}}", r"objectives.energy.nodes: unknown key; allowed: "
     r"aggregate, quick, solver"),
    ("common: {terrain: a.yaml, terrains: []}", r"common.terrains: give terrain \(one\) or "
     r"terrains"),
    ("normalize: {total_mass: 32, mass: {cedar: m_body}}", r"normalize.mass: names no rover "
     r"of the studies: cedar; rovers: rocker_bogie, six_wheeler"),
    ("climb: {off: true, mu: -1}", r"climb.mu: must be > 0"),
    ("soil: {speed: 0.2}", r"soil.terrain: missing"),
    (f"soil: {{terrain: {ROOT / 'configs' / 'bump.yaml'}}}", r"soil.terrain: bump.yaml has no "
     r"soil"),
    (f"soil: {{terrain: {ROOT / 'configs' / 'sand_bump.yaml'}, step: 0}}", r"soil.step: must"),
    ("soil: [1]", r"soil: must be a mapping"),
    # A soil objective needs soft ground: the derived study says which and why.
    ("objectives: [sinkage]", r"studies\[0\] \(rocker_bogie_energy.yaml, objective sinkage\): "
     r"objective.sinkage: is a soft-soil objective: the terrain 'bump' is rigid"),
])
def test_bad_compare_files_are_refused_with_the_key(tmp_path, extra, match):
    body = GOOD.replace("objectives: [energy]\n", "") if extra.startswith("objectives") \
        else GOOD
    with pytest.raises(ConfigError, match=match):
        load_compare(_compare(tmp_path, body + extra + "\n"))


def test_course_energy_is_the_sum_over_the_summed_distance():
    from types import SimpleNamespace

    from rover_opt.design.compare import ClimbSettings
    from rover_opt.design.compare.run import _row
    from rover_opt.design.verify import METRIC_NAMES

    def m(e, per_m):
        return {**{k: 1.0 for k in METRIC_NAMES}, "energy_J": e, "energy_J_per_m": per_m}

    # 2 J over 2 m and 3 J over 6 m: 5 J over 8 m; the top level is the worst terrain's.
    summary = SimpleNamespace(optimized=m(3.0, 1.0), per_terrain={
        "a": {"optimized": m(2.0, 1.0)}, "b": {"optimized": m(3.0, 0.5)}})  # a StudySummary's
    c = type("C", (), {"climb": ClimbSettings(0.6, 0.0, 1e-3), "soil": None})()
    row = _row(c, "r", "energy", "optimal", summary, "optimized", None)
    assert row["course_energy_J"] == 5.0 and row["course_energy_J_per_m"] == 0.625
    assert row["energy_J"] == 3.0 and math.isnan(row["climb_height_over_r_optimal"])


def test_climb_switches(tmp_path):
    assert load_compare(_compare(tmp_path, GOOD + "climb: false\n")).climb is None
    assert load_compare(_compare(tmp_path, GOOD + "climb: {off: true}\n")).climb is None
    c = load_compare(_compare(tmp_path, GOOD + "climb: true\n")).climb
    assert (c.mu, c.speed, c.tol) == (None, 0.0, 1e-3)


def test_a_study_may_not_undo_the_normalization(tmp_path):
    base = (ROOT / "studies" / "rocker_bogie_energy.yaml").read_text().replace(
        "../configs", str(ROOT / "configs"))
    body = GOOD.replace("STUDIES/rocker_bogie_energy.yaml", str(tmp_path / "rb.yaml"))
    for line, norm, p in [("  r: {lower: 0.09, upper: 0.11}", "{wheel_radius: 0.1}", "r"),
                          ("  m_body: {lower: 20, upper: 26}", "{total_mass: 30}", "m_body")]:
        (tmp_path / "rb.yaml").write_text(base.replace("design:\n", f"design:\n{line}\n"))
        with pytest.raises(ConfigError, match=rf"studies\[0\]: its design lists {p}, which "
                           "normalize fixes"):
            load_compare(_compare(tmp_path, body + f"normalize: {norm}\n"))


def test_reserved_names_and_settings_order(tmp_path):
    from rover_opt.design.compare.spec import _set

    # Setting a terrain drops the study's terrains and aggregate whatever the key order; an
    # aggregate set with it stays (and the study refuses it: one terrain takes none).
    assert _set({"terrains": [1], "aggregate": "sum"}, {"aggregate": "worst", "terrain": "b"}
                ) == {"terrain": "b", "aggregate": "worst"}
    assert _set({"terrain": "a"}, {"terrains": [1], "aggregate": "sum"}) == {
        "terrains": [1], "aggregate": "sum"}
    (tmp_path / "initial.yaml").write_text((ROOT / "studies" / "rocker_bogie_energy.yaml")
                                           .read_text().replace("../configs",
                                                                str(ROOT / "configs"))
                                           .replace("name: rocker_bogie_energy",
                                                    "name: initial"))
    body = ("studies: [STUDIES/six_wheeler_energy.yaml, " + str(tmp_path / "initial.yaml")
            + "]\n")
    with pytest.raises(ConfigError, match=r"studies\[1\]: a study name may not be 'initial'"):
        load_compare(_compare(tmp_path, body))
    (tmp_path / "summary.json.yaml").write_text((ROOT / "studies" / "rocker_bogie_energy.yaml")
                                                .read_text().replace("../configs",
                                                                     str(ROOT / "configs")))
    body = ("studies: [STUDIES/six_wheeler_energy.yaml, " + str(tmp_path / "summary.json.yaml")
            + "]\n")
    with pytest.raises(ConfigError, match=r"studies\[1\]: a study's run folder may not be "
                       "'summary.json'"):
        load_compare(_compare(tmp_path, body))
    body = "studies: [STUDIES/six_wheeler_energy.yaml, " + str(ROOT / "configs" / "bump.yaml")
    with pytest.raises(ConfigError, match=r"studies\[1\]: bump.yaml is a terrain file, not a "
                       "study"):
        load_compare(_compare(tmp_path, body + "]\n"))


def test_one_study_per_rover_when_objectives_are_given(tmp_path):
    body = GOOD.replace("six_wheeler_energy", "rocker_bogie_energy")
    with pytest.raises(ConfigError, match="share a file name"):
        load_compare(_compare(tmp_path, body))
    (tmp_path / "rb2.yaml").write_text((ROOT / "studies" / "rocker_bogie_energy.yaml")
                                       .read_text().replace("../configs", str(ROOT / "configs")))
    body = GOOD.replace("STUDIES/six_wheeler_energy.yaml", str(tmp_path / "rb2.yaml"))
    with pytest.raises(ConfigError, match=r"studies\[1\]: a second study of rover "
                       "'rocker_bogie'"):
        load_compare(_compare(tmp_path, body))


# ---- the march through dead points ----------------------------------------------------------

@pytest.fixture(scope="module")
def rocker_bogie():
    return load_rover(ROVERS["rocker_bogie"])


def test_quasi_static_friction_need_does_not_depend_on_the_reference_wheel(rocker_bogie):
    """The states of a crossing are one curve in coordinate space whichever wheel's position
    parameterizes it; at rest, its equation of motion changes by a positive factor only, so
    μ_req must agree to LP precision (both modes)."""
    needs = [step_need(dataclasses.replace(rocker_bogie, reference_wheel=w), 0.06)
             for w in rocker_bogie.wheel_names]
    for opt, eq in needs[1:]:
        assert opt == pytest.approx(needs[0][0], rel=1e-8)
        assert eq == pytest.approx(needs[0][1], rel=1e-8)


@pytest.mark.slow
def test_a_dead_point_of_the_reference_wheel_is_marched_through(rocker_bogie):
    """Against a 9 cm wall the rocker-bogie's bogie must roll back while the front wheel goes
    up: the middle (reference) wheel stops, and marching its position alone fails. At rest
    the crossing is marched on by the wheels that do move (here the front one, until the
    middle one moves forward again); every state closes, the route is covered to its end, and
    each state's μ_req equals that of the same state evaluated with the model of another
    wheel's parameterization."""
    T = Terrain((Step(0.09, 0.0),), name="wall", smoothing=1e-3)
    m = RoverModel(rocker_bogie, T, exact=True)
    lo, hi = m.kin.route(m.theta0)
    with pytest.raises(AssemblyError):
        m.kin.march(np.linspace(lo, hi, int((hi - lo) / 2e-3) + 1), m.theta0)
    prof = friction_profile(m, step=2e-3)
    assert any("marched by" in k for k in prof.kind)
    assert prof.s[-1] == pytest.approx(hi, abs=1e-9)
    th = m.theta0
    for c in prof.states[:: 25]:
        assert np.abs(np.asarray(m.kin.closure(c=c, theta=th)["phi"])).max() < 1e-9
    # The front wheel went up the wall and over: its centre ends 9 cm higher.
    P = m.kin.positions(prof.states[-1], th)
    assert P["W3"][1] == pytest.approx(0.09 + rocker_bogie.parameters["r"], abs=1e-9)
    from rover_opt.analysis.crossing import reparameterized
    from rover_opt.analysis.friction import FrictionSolver
    other = reparameterized(m, "w1")
    marched = np.flatnonzero([k.endswith("marched by w3") for k in prof.kind])
    assert len(marched) >= 10
    for i in marched[:: 3]:
        need = FrictionSolver(other).at(other.evaluate(prof.states[i], th), 0.0)
        # To the LPs' precision: their equality slack is in the units of the parameterization,
        # and where no friction is needed (μ_req ≈ 0) the LPs' rounding is 1e-9.
        assert need.optimal == pytest.approx(prof.optimal[i], rel=1e-5, abs=1e-9)
    # Friction, not the parameterization, now limits it: more than μ = 0.6 is needed.
    assert 0.6 < prof.worst("optimal")[0] < 1.0
    with pytest.raises(AssemblyError):  # at a speed the parameterization matters: refused
        friction_profile(m, speed=0.2, step=2e-3)


# ---- a comparison run -------------------------------------------------------------------------

SMALL = """name: small
studies: [STUDIES/rocker_bogie_energy.yaml, STUDIES/six_wheeler_energy.yaml]
normalize: {total_mass: 30.0, wheel_radius: 0.10}
common:
  terrain: CONFIGS/step_low.yaml
  quick: {nodes: 30, backoff: 0.08}
objectives: [energy]
climb: {mu: 0.6, tol: 0.05}
draw_on: step_low
soil: {terrain: CONFIGS/sand_bump.yaml, step: 0.05}
"""


@pytest.fixture(scope="module")
def small_compare(tmp_path_factory):
    """Two rovers over the low step, quick (the shipped comparison's course is run by
    benchmarks/bench_topologies.py)."""
    tmp = tmp_path_factory.mktemp("cmp")
    f = tmp / "small.yaml"
    f.write_text(SMALL.replace("STUDIES", str(ROOT / "studies"))
                 .replace("CONFIGS", str(ROOT / "configs")))
    out = tmp / "run"
    assert main(["compare", str(f), "--quick", "--out", str(out), "--quiet", "--workers",
                 "2"]) == 0
    return out


@pytest.mark.slow
def test_compare_scores_every_rover_and_design(small_compare):
    out = small_compare
    t = pd.read_csv(out / "compare.csv")
    assert list(t.columns[:3]) == ["rover", "design", "status"]
    assert {"energy_J_per_m", "mu_required_optimal", "mu_required_equal",
            "climb_height_over_r_optimal", "climb_height_over_r_equal"} <= set(t.columns)
    assert list(zip(t["rover"], t["design"], strict=True)) == [
        ("rocker_bogie", "initial"), ("rocker_bogie", "energy"),
        ("six_wheeler", "initial"), ("six_wheeler", "energy")]
    s = json.loads((out / "summary.json").read_text())
    assert [v["total_mass_kg"] for v in s["rovers"].values()] == pytest.approx([30.0, 30.0])
    for rv in ("rocker_bogie", "six_wheeler"):
        assert total_mass(load_rover(out / "inputs" / f"rover_{rv}.yaml")) == pytest.approx(30.0)
        # The study ran the normalized rover, and its design keeps the normalized mass.
        study = yaml.safe_load((out / f"{rv}_energy" / "study.yaml").read_text())
        assert study["rover"].endswith(f"inputs/rover_{rv}.yaml")
        assert total_mass(load_rover(out / f"{rv}_energy" / "design.yaml")) == \
            pytest.approx(30.0, rel=1e-12)
        st = json.loads((out / f"{rv}_energy" / "summary.json").read_text())
        row = t[(t["rover"] == rv) & (t["design"] == "energy")].iloc[0]
        assert row["status"] == st["status"]
        assert row["energy_J"] == pytest.approx(st["optimized"]["energy_J"], rel=1e-12)
        # The initial row is the normalized rover's re-run, not the description's.
        ini = t[(t["rover"] == rv) & (t["design"] == "initial")].iloc[0]
        assert ini["energy_J"] == pytest.approx(st["initial"]["energy_J"], rel=1e-12)
    # One terrain: the course is that route.
    assert np.allclose(t["course_energy_J"], t["energy_J"], rtol=1e-12)
    assert np.allclose(t["course_energy_J_per_m"], t["energy_J_per_m"], rtol=1e-12)
    for f in ("compare.png", "worst_states.png"):
        assert (out / f).stat().st_size > 10_000
    assert set(s["worst_states"]) == {"rocker_bogie/initial", "rocker_bogie/energy",
                                      "six_wheeler/initial", "six_wheeler/energy"}


@pytest.mark.slow
def test_compare_climb_heights_are_those_of_the_climb_command(small_compare, capsys):
    out = small_compare
    t = pd.read_csv(out / "compare.csv")
    for rv, design, file in [("rocker_bogie", "energy", out / "rocker_bogie_energy" /
                              "design.yaml")]:
        capsys.readouterr()
        assert main(["climb", str(file), "--mu", "0.6", "--tol", "0.05", "--json"]) == 0
        d = json.loads(capsys.readouterr().out)
        row = t[(t["rover"] == rv) & (t["design"] == design)].iloc[0]
        assert row["climb_height_over_r_optimal"] == d["optimal"]["height_over_r"]
        assert row["climb_height_over_r_equal"] == d["equal"]["height_over_r"]
        assert math.isfinite(d["optimal"]["height_over_r"])


@pytest.mark.slow
def test_compare_refuses_to_overwrite_and_keeps_its_inputs(small_compare, capsys):
    out = small_compare
    f = out.parent / "small.yaml"
    before = (out / "compare.csv").read_text()
    assert main(["compare", str(f), "--quick", "--out", str(out), "--quiet"]) == 2
    assert "exists" in capsys.readouterr().err
    assert (out / "compare.csv").read_text() == before
    # The derived studies load back and run as they stand.
    assert main(["check", str(out / "inputs" / "study_six_wheeler_energy.yaml")]) == 0


@pytest.mark.slow
def test_compare_soil_columns_are_those_of_traverse(small_compare, capsys):
    """Every design's soil columns equal `rover-opt traverse` of its design file on the same
    soil terrain (the same step and speed)."""
    t = pd.read_csv(small_compare / "compare.csv")
    assert {"soil_crosses_optimal", "soil_energy_J", "soil_max_sinkage_mm"} <= set(t.columns)
    row = t[(t["rover"] == "six_wheeler") & (t["design"] == "energy")].iloc[0]
    design = small_compare / "six_wheeler_energy" / "design.yaml"
    assert main(["traverse", str(design), "--terrain", str(ROOT / "configs" / "sand_bump.yaml"),
                 "--step", "0.05", "--json", "--quiet"]) in (0, 1)
    s = json.loads(capsys.readouterr().out)
    assert bool(row["soil_crosses_optimal"]) == s["optimal"]["feasible"]
    assert bool(row["soil_crosses_equal"]) == s["equal"]["feasible"]
    if s["optimal"]["feasible"]:
        assert row["soil_energy_J"] == pytest.approx(s["optimal"]["energy_J"], rel=1e-9)
        assert row["soil_energy_J_per_m"] == pytest.approx(s["optimal"]["energy_J_per_m"],
                                                           rel=1e-9)
    assert row["soil_max_sinkage_mm"] == pytest.approx(
        1e3 * s["optimal"]["max_sinkage_m"]["value"], rel=1e-9)
