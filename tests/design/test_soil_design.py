"""The design NLP on soft soil (docs/model.md §18.4) against the controller on soil solved
state by state (§18.2): the NLP's start is that controller, a design held fixed solves to its
energy, each soil objective improves on the start, and a study on sand is refused what it
cannot mean. Its Jacobian and Hessian are checked with the others' in test_transcription."""

import json
import math
import re

import numpy as np
import pytest
import yaml

from rover_opt import RoverModel, load_rover, load_terrain
from rover_opt.analysis.soil import soil_profile
from rover_opt.cli import main
from rover_opt.core.errors import ConfigError
from rover_opt.design.limits import Limits
from rover_opt.design.nlp import DesignProblem, DesignVariable
from rover_opt.design.nlp.sparse import trapezoid_weights
from rover_opt.design.study import load_study
from rover_opt.design.study.soil import soil_ground
from rover_opt.rover.soil_traction import soil_wheel
from tests.common import CEDRA, ROOT

SAND = ROOT / "configs" / "sand_bump.yaml"
SAND_STUDY = ROOT / "studies" / "cedra_sand.yaml"
SPEED = 0.2
NAMES = ("l2", "l5", "l9", "k", "r")


def sand_problem(n=5, names=NAMES, rel=0.2, margin=True):
    """CEDRA over the sand bump on ``n`` nodes with ``names`` free within ±``rel``."""
    m = RoverModel(load_rover(CEDRA), load_terrain(SAND))
    lo, hi = m.kin.route(m.theta0)
    xs = np.linspace(lo, hi, n)
    vs = [DesignVariable(k, m.param(k), (1 - rel) * m.param(k), (1 + rel) * m.param(k))
          for k in names]
    lim = Limits.for_rover(m.rover, max_length=1.1)
    weights = {"drawbar_margin": 1.0} if margin else {}
    return DesignProblem(m, vs, xs, SPEED, lim, extras=("mass",),
                         soil=soil_ground(m, weights, 0.0))


@pytest.fixture(scope="module")
def sand():
    return sand_problem(8, ("l2", "l5", "l9", "k"))


def _controller(prob, C, theta):
    """§18.2's least-loss controller at the NLP's nodes, solved state by state."""
    m = prob.model
    return soil_profile(m, soil_wheel(m, theta), lambda x: m.terrain.soil, SPEED,
                        max_slip=prob.soil.max_slip, theta=theta, states=(prob.xs, C),
                        modes=("optimal",), N_min=prob.limits.N_min)


def _nlp_energy(prob, prof, C, theta):
    """The NLP's quadrature of a profile's lost power: Σ w_i·loss_i·ρ_i/u."""
    g_s = prob.model.kin.path_g_s(prob.xs, theta)
    loss = prof.by_mode["optimal"]["loss_W"]
    return float(np.dot(trapezoid_weights(prob.xs), loss / g_s / SPEED))


def _objectives(prob, x):
    return dict(zip(prob.objective_names, (float(v) for v in prob.functions["objectives"](x)),
                    strict=True))


def test_the_start_is_the_controller_on_soil(sand):
    """At the initial design every row holds at the controller's forces, and the NLP's
    energy, sinkage, slip, margin and motor torques are the controller's."""
    x0 = sand.x0()
    v = sand.node_values(x0)
    assert np.abs(v["eq"]).max() < 1e-10  # closure, eq. 54, DP(W, s) = f, W(θ1) = N/n
    assert v["ineq"].min() > -1e-10
    th = sand.space.theta_init
    prof = _controller(sand, sand.warm.C, th)
    d = prof.by_mode["optimal"]
    assert d["success"].all()
    obj = _objectives(sand, x0)
    assert obj["energy"] == pytest.approx(_nlp_energy(sand, prof, sand.warm.C, th), rel=1e-9)
    assert obj["sinkage"] == pytest.approx(d["sinkage_m"].max(), rel=1e-9)
    assert obj["slip"] == pytest.approx(np.abs(d["slip"]).max(), rel=1e-9)
    assert obj["drawbar_margin"] == pytest.approx(d["margin"].min(), rel=1e-9)
    counts = np.asarray(sand.model.counts)
    assert np.allclose(v["tau_phys"].T, d["torque_Nm"] / counts, rtol=1e-9, atol=1e-12)
    # The soil loses energy the rigid ground does not: more than its least copper loss.
    assert obj["energy"] > 1.5 * float(np.dot(prof.dt, prof.rigid_power_W))


def test_a_design_held_fixed_solves_to_the_controller_energy():
    """With no parameter free the NLP is the controller at every node at once: its energy
    optimum is the start's, which is the controller's state-by-state optimum."""
    prob = sand_problem(6, names=(), margin=False)
    e0 = _objectives(prob, prob.x0())["energy"]
    res = prob.solve({"energy": 1.0}, tol=1e-9, max_iter=200)
    assert res.success
    assert res.objectives["energy"] == pytest.approx(e0, rel=1e-6)


@pytest.fixture(scope="module")
def solved(sand):
    return {k: sand.solve({k: 1.0}, tol=1e-7, max_iter=300)
            for k in ("energy", "peak_torque", "sinkage", "slip", "drawbar_margin")}


@pytest.mark.parametrize("name,better", [("energy", -1), ("peak_torque", -1), ("sinkage", -1),
                                         ("slip", -1), ("drawbar_margin", 1)])
def test_each_soil_objective_improves_on_the_start(sand, solved, name, better):
    res = solved[name]
    assert res.success, res.status
    start = _objectives(sand, sand.x0())[name]
    # Better by more than the solver's tolerance (the start is not an optimum of any).
    assert better * (res.objectives[name] - start) > 1e-3 * abs(start)
    # Each reported value is the wheels' own, never an epigraph bound left loose.
    others = {k: v.objectives for k, v in solved.items()}
    assert all(o["slip"] <= sand.soil.max_slip + 1e-7 for o in others.values())
    assert all(o["drawbar_margin"] > -1e-6 for o in others.values())  # |s| ≤ s_max: M ≥ 0


def test_the_energy_optimum_is_the_controller_at_its_states(sand, solved):
    """Re-solving the controller state by state at the optimum's own states and design
    gives the NLP's energy: the NLP's forces are the least-loss ones there."""
    res = solved["energy"]
    prof = _controller(sand, res.solution.C, res.theta)
    assert prof.by_mode["optimal"]["success"].all()
    assert res.objectives["energy"] == pytest.approx(
        _nlp_energy(sand, prof, res.solution.C, res.theta), rel=1e-5)
    assert res.objectives["slip"] == pytest.approx(
        np.abs(prof.by_mode["optimal"]["slip"]).max(), rel=1e-3)


def test_a_maximized_margin_reports_its_own_sensitivities(solved):
    """The margin is maximized (a negative weight): its design gradient is in margin per
    unit of parameter, finite, not a division by a zero positive weight."""
    g = solved["drawbar_margin"].design_gradient
    assert g and all(math.isfinite(v) for v in g.values())


def _sand_study(tmp_path, change=lambda d: None):
    d = yaml.safe_load(SAND_STUDY.read_text())
    d["rover"] = str(CEDRA)
    d["terrain"] = str(SAND)
    change(d)
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


def _small(d):
    """Four parameters free, 10 nodes, a re-run at 10 states per node: a CI-sized study."""
    d["design"] = {k: d["design"][k] for k in ("l2", "l5", "l9", "k")}
    d["quick"].update(nodes=10, verify_factor=10)


def test_a_quick_study_on_sand_is_optimal_and_its_rerun_agrees(tmp_path):
    out = tmp_path / "run"
    p = _sand_study(tmp_path, _small)
    assert main(["study", str(p), "--quick", "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "optimal"
    ini, opt = s["initial"], s["optimized"]
    # The re-run on soil (the controller at 100 states, not the NLP) says the design is
    # better, and agrees with the NLP's nodes to discretization accuracy.
    assert opt["energy_J"] < ini["energy_J"]
    assert opt["energy_J"] == pytest.approx(opt["soil_energy_J"], rel=1e-12)
    assert s["nlp_objectives_at_nodes"]["energy"] == pytest.approx(opt["energy_J"], rel=0.02)
    assert opt["max_slip"] <= load_rover(CEDRA).ground.max_slip + 1e-9
    for k in ("max_sinkage_m", "min_drawbar_margin"):
        assert math.isfinite(opt[k])
    # No Coulomb friction on soil: its metrics are not reported as numbers.
    assert opt["mu_required_optimal"] is None or math.isnan(opt["mu_required_optimal"])
    assert s["verification_violations"] == []


BAD = [
    (lambda d: d.update(terrain=str(ROOT / "configs" / "bump.yaml"), objective="sinkage"),
     r"objective\.sinkage: is a soft-soil objective: the terrain 'bump' is rigid"),
    (lambda d: d.update(objective="friction_required"),
     r"objective\.friction_required: on soil the friction needed is the soil's"),
    (lambda d: d.update(objective={"energy": 1, "battery_energy": 1}),
     r"objective\.battery_energy: the battery's energy on soil is not built yet"),
    (lambda d: d.update(speed={"profile": "free", "max": 0.3}),
     r"speed\.profile: a free speed profile on soil is not built yet"),
    (lambda d: d.update(objective="slipperiness"), r"objective\.slipperiness: unknown objective"),
    (lambda d: d.update(objective={"drawbar_margin": -1}), r"objective\.drawbar_margin: must be"),
]


@pytest.mark.parametrize("change,msg", BAD)
def test_what_a_study_on_soil_cannot_mean_is_refused(tmp_path, capsys, change, msg):
    p = _sand_study(tmp_path, change)
    with pytest.raises(ConfigError, match=msg):
        load_study(p, quick=True)
    assert main(["study", str(p), "--quick", "--out", str(tmp_path / "run"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "run").exists()


def test_a_rover_without_a_wheel_width_is_refused_on_sand(tmp_path):
    d = yaml.safe_load(CEDRA.read_text())
    d["wheel"].pop("width")
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(d))
    p = _sand_study(tmp_path, lambda s: s.update(rover=str(tmp_path / "r.yaml")))
    with pytest.raises(ConfigError, match=r"wheel\.width: the terrain 'sand_bump' is soft soil"):
        load_study(p)


def test_soil_patches_are_refused_for_a_design(tmp_path):
    t = yaml.safe_load(SAND.read_text())
    t.pop("soil")
    t["soil_patches"] = [{"from": -0.5, "to": 0.5, "soil": "lete_sand"}]
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(t))
    p = _sand_study(tmp_path, lambda s: s.update(terrain=str(tmp_path / "t.yaml")))
    with pytest.raises(ConfigError, match=r"soil_patches: a design on soil needs one soil"):
        load_study(p)


@pytest.mark.parametrize("objectives,terrain,msg", [
    (("energy", "sinkage"), "bump.yaml",
     r"objectives: sinkage is a soft-soil objective, and the terrain 'bump'"),
    (("energy", "friction_required"), "sand_bump.yaml",
     r"objectives: friction_required on the soil of 'sand_bump'"),
])
def test_a_sweep_the_ground_cannot_carry_is_refused(tmp_path, objectives, terrain, msg):
    from rover_opt.core.errors import ArgumentError
    from rover_opt.design.sweep import run_pareto

    p = _sand_study(tmp_path, lambda d: d.update(terrain=str(ROOT / "configs" / terrain)))
    with pytest.raises(ArgumentError, match=msg):
        run_pareto(p, objectives, 3, out=tmp_path / "front", progress=False)
    assert not (tmp_path / "front").exists()


def test_a_pareto_sweep_trades_energy_for_drawbar_margin(tmp_path):
    """The margin is maximized: along the front the NLP's energy rises as the margin's bound
    tightens, and the re-run (each point with the controller its NLP assumes: the most
    margin for the margin's own end) shows the same trade: more margin for more energy."""
    from rover_opt.design.sweep import is_monotone, run_pareto

    p = _sand_study(tmp_path, _small)
    res = run_pareto(p, ("energy", "drawbar_margin"), 3, out=tmp_path / "front", quick=True,
                     progress=False)
    st = res.store.set_index("kind")
    assert st.loc["min_a", "status"] == "optimal" and st.loc["min_b_raw", "status"] == "optimal"
    f = res.front.sort_values("nlp_b")
    assert f["nlp_a"].is_monotonic_increasing
    assert is_monotone(res.front, "energy", "drawbar_margin")
    assert not is_monotone(res.front, "energy", "sinkage")  # read as minimized, it is not
    lo, hi = st.loc["min_a"], st.loc["min_b_raw"]
    assert hi["energy_J"] > lo["energy_J"] and hi["min_drawbar_margin"] > lo["min_drawbar_margin"]


def test_is_monotone_reads_a_maximized_objective_the_other_way():
    import pandas as pd

    from rover_opt.design.sweep import is_monotone

    # Minimized b: tightening b (smaller) may only make a worse (larger).
    f = pd.DataFrame({"status": ["optimal"] * 3, "nlp_b": [3.0, 2.0, 1.0],
                      "nlp_a": [1.0, 2.0, 3.0]})
    assert is_monotone(f, "energy", "peak_torque")
    assert not is_monotone(f, "energy", "drawbar_margin")
    # Maximized b: tightening b (larger) may only make a worse.
    g = f.assign(nlp_b=[1.0, 2.0, 3.0])
    assert is_monotone(g, "energy", "drawbar_margin")


def _course(tmp_path, objective, terrains=("flat.yaml", "sand_bump.yaml"), nodes=10):
    d = yaml.safe_load(SAND_STUDY.read_text())
    _small(d)
    d.pop("terrain")
    d["rover"] = str(CEDRA)
    d["terrains"] = [{"file": str(ROOT / "configs" / t), "weight": 1} for t in terrains]
    d.update(aggregate="worst", objective=objective)
    d["quick"]["nodes"] = nodes  # the reference bump (rigid) needs 30
    p = tmp_path / "course.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


def test_a_course_of_hard_ground_and_sand_shares_one_design(tmp_path):
    """A soil objective applies to the course's soft terrains only; the rigid one keeps its
    friction and its metrics, the sand's re-run is on soil; the worst of both is reported."""
    out = tmp_path / "run"
    p = _course(tmp_path, {"energy": 1.0, "sinkage": 1.0})
    assert main(["study", str(p), "--quick", "--out", str(out), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "optimal"
    hard, sand = s["per_terrain"]["flat"], s["per_terrain"]["sand_bump"]
    assert "max_sinkage_m" not in hard["optimized"]
    assert hard["optimized"]["mu_required_optimal"] <= 0.6
    assert "sinkage" not in hard["nlp_objectives_at_nodes"]
    # Each scenario's NLP objective is its own: the sand's energy is the soil's.
    assert sand["optimized"]["energy_J"] > 10 * hard["optimized"]["energy_J"]
    assert sand["nlp_objectives_at_nodes"]["energy"] == pytest.approx(
        sand["optimized"]["energy_J"], rel=0.02)
    assert s["optimized"]["max_sinkage_m"] == sand["optimized"]["max_sinkage_m"]
    assert s["optimized"]["energy_J"] == max(hard["optimized"]["energy_J"],
                                             sand["optimized"]["energy_J"])


def test_a_soil_objective_on_a_course_without_soil_is_refused(tmp_path):
    p = _course(tmp_path, "slip", terrains=("bump.yaml", "step_low.yaml"), nodes=30)
    with pytest.raises(ConfigError, match=r"objective\.slip: is a soft-soil objective"):
        load_study(p, quick=True)


def test_a_course_whose_soil_objective_nothing_carries_is_refused(tmp_path):
    """A hostile-input trial found these accepted: a rigid terrain that carries none of the
    objectives is always the worst (at 0) and the study did nothing, 'optimal'; a soft
    terrain of weight 0 carried the soil objective alone."""
    p = _course(tmp_path, "drawbar_margin")
    with pytest.raises(ConfigError, match=r"aggregate: worst over the terrains: flat is rigid "
                                          r"and carries none of the objectives"):
        load_study(p, quick=True)

    def zero(d):
        d["terrains"][1]["weight"] = 0

    d = yaml.safe_load(p.read_text())
    d.update(aggregate="sum", objective="sinkage")
    zero(d)
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError, match=r"terrains: objective sinkage applies on soft "
                                          r"terrains only, and none of them has a weight > 0"):
        load_study(p, quick=True)


def test_a_friction_limit_on_soil_alone_is_said_to_be_unused(tmp_path):
    """A hostile-input trial found it silently ignored; a compare moving an energy study
    onto sand keeps its friction constraint, so it is a warning, not a refusal."""
    import logging

    records: list[logging.LogRecord] = []
    h = logging.Handler()
    h.emit = records.append
    lg = logging.getLogger("rover_opt")
    lg.addHandler(h)
    try:
        load_study(_sand_study(tmp_path, lambda d: d["constraints"].update(
            friction={"mu": 0.05})))
    finally:
        lg.removeHandler(h)
    assert any("constraints.friction is not used on soft soil" in r.getMessage()
               for r in records)
    # In a course with rigid ground too, the rigid terrain keeps its friction rows.
    c = _course(tmp_path, "energy")
    d = yaml.safe_load(c.read_text())
    d["constraints"]["friction"] = {"mu": 0.6}
    c.write_text(yaml.safe_dump(d))
    assert load_study(c, quick=True)[0].limits.mu == 0.6


def test_check_refuses_a_rim_wider_than_a_rim(tmp_path, capsys):
    d = yaml.safe_load(CEDRA.read_text())
    d["wheel"]["width"] = 50
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(d))
    assert main(["check", str(tmp_path / "r.yaml")]) == 2
    err = capsys.readouterr().err
    assert re.search(r"wheel\.width: must be in \[0\.001, 5\] m \(a rim\), got 50", err)


@pytest.mark.parametrize("objective,metric,better", [("slip", "max_slip", -1),
                                                     ("drawbar_margin", "min_drawbar_margin", 1)])
def test_a_soil_objective_improves_in_the_rerun_too(tmp_path, objective, metric, better):
    """A hostile-input trial found the re-run's least-power controller undoing a slip or
    margin design (worse than the start, reported optimal): both designs are now re-run with
    the controller the objective assumes (the least largest slip, the most margin)."""
    out = tmp_path / "run"
    p = _sand_study(tmp_path, lambda d: (_small(d), d.update(objective=objective)))
    code = main(["study", str(p), "--quick", "--out", str(out), "--quiet"])
    s = json.loads((out / "summary.json").read_text())
    assert code == (0 if s["status"] == "optimal" else 1)
    ini, opt = s["initial"][metric], s["optimized"][metric]
    assert better * (opt - ini) > 0, (ini, opt)
