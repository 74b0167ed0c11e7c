"""The built CEDRA in the design NLP (docs/model.md §17): pin forces and stress rows at the
nodes against the numeric pin forces and stresses of the re-run, the structural margin metric,
and an NLP in which a tube size is a design variable and its stress binds."""

import numpy as np
import pytest

from rover_opt import RoverModel, load_rover, load_terrain, rover_from_dict
from rover_opt.design.limits import Limits
from rover_opt.design.nlp import DesignProblem, DesignVariable
from rover_opt.design.verify import evaluate_design
from rover_opt.rover.dynamics import GRAVITY
from rover_opt.rover.stress import link_stresses
from tests.common import BUMP, ROOT

BUILT = ROOT / "configs" / "cedra_built.yaml"
SPEED = 0.2


@pytest.fixture(scope="module")
def built():
    return RoverModel(load_rover(BUILT), load_terrain(BUMP))


def _problem(model, names=("l2", "l5", "l13", "l0", "k"), sf=2.0, n=12, **kw):
    lo, hi = model.kin.route(model.theta0)
    xs = np.linspace(lo, hi, n)
    vs = [DesignVariable(k, model.param(k), 0.8 * model.param(k), 1.2 * model.param(k))
          for k in names]
    lim = Limits.for_rover(model.rover, safety_factor=sf, **kw)
    return DesignProblem(model, vs, xs, SPEED, lim, extras=("mass",), stress="all")


def test_node_pin_forces_and_stress_rows_are_the_reruns(built):
    """At the start (the simulator's states and QP torques), every node's pin-force rows
    vanish and its stress rows are (σ_allow − σ)/scale with σ from the numeric
    (least-squares) pin forces: the NLP's square subset of balances is the same solution."""
    prob = _problem(built)
    x0 = prob.x0()
    v = prob.node_values(x0)
    assert np.abs(v["eq"]).max() < 1e-9
    names = prob.nodes.ineq_names
    rows = [i for i, nm in enumerate(names) if nm.startswith("stress ")]
    assert len(rows) >= 15  # every loaded section of the five links
    th = prob.space.theta_init
    T = built.evaluate_route(prob.warm.C, th)
    sf = prob.limits.safety_factor
    for i in (0, 5, len(prob.xs) - 1):
        tau = prob.warm.traction[i].tau
        N, f = T.at(i).ground_forces(SPEED, tau)
        res = link_stresses(built, prob.warm.C[i], th, SPEED, T.at(i).udot(SPEED, tau), tau, N,
                            f, sf)
        by = {f"stress {s.link} at {s.end} (member {s.member})": s for s in res.sections}
        scale = 276e6 / sf
        for r in rows:
            s = by[names[r]]
            allow = 276e6 / sf
            # The row's smooth |M|, |N| (δ = 1e-3 N·m, 1e-2 N) sit above the exact ones by at
            # most δ·c/I + δ/A, a few kPa: the NLP is on the safe side.
            got = v["ineq"][r, i] * scale
            assert allow - s.stress - 5e3 <= got <= allow - s.stress + 1e-6
    # The warm start's pin forces are the joint solve's: the body pins carry the weight.
    L = prob.layout
    F = x0[:-1].reshape(len(prob.xs), L.size)[:, L["F"]]
    assert np.abs(F).max() * GRAVITY * 32.0 > 50.0


def test_structural_margin_is_the_least_over_the_route(built):
    span = built.kin.route(built.theta0)
    lim = Limits.for_rover(built.rover, safety_factor=2.0)
    met, df, route = evaluate_design(built, built.theta0, SPEED, span, 120, lim,
                                     friction_needed=False)
    assert met.structural_margin == pytest.approx(df["structural_margin"].min(), rel=1e-12)
    # σ of about 21 MPa against 138 MPa (yield / 2): a margin near 0.85.
    assert 0.8 < met.structural_margin < 0.9
    # By hand at the worst state, with the model's own ground forces.
    k = int(df["structural_margin"].idxmin())
    tau = np.array([df[f"tau_{w}"][k] for w in built.rover.wheel_names])
    t = route.terms.at(k)
    N, f = t.ground_forces(SPEED, tau)
    res = link_stresses(built, route.C[k], built.theta0, SPEED, t.udot(SPEED, tau), tau, N, f,
                        2.0)
    assert res.least_margin == pytest.approx(met.structural_margin, rel=1e-9)
    # A safety factor the tubes cannot meet is reported.
    lim15 = Limits.for_rover(built.rover, safety_factor=30.0)
    bad, _, _ = evaluate_design(built, built.theta0, SPEED, span, 60, lim15,
                                friction_needed=False)
    assert bad.structural_margin < 0
    assert any("exceeds yield / 30" in x for x in bad.violations)
    # A rover without a structure has no margin.
    plain = RoverModel(load_rover(ROOT / "configs" / "cedra.yaml"), load_terrain(BUMP))
    m2, _, _ = evaluate_design(plain, plain.theta0, SPEED, plain.kin.route(plain.theta0), 40,
                               Limits.for_rover(plain.rover), friction_needed=False)
    assert np.isnan(m2.structural_margin)


def _sized(link):
    """The built CEDRA with one link's round tube sized by a parameter D_x (wall 8 % of it)."""
    d = load_rover(BUILT).to_dict()
    d["parameters"]["D_x"] = 0.02
    d["structure"]["sections"]["x_tube"] = {"shape": "round_tube", "outer": "D_x",
                                            "wall": "0.08*D_x"}
    d["structure"]["links"][link]["section"] = "x_tube"
    return RoverModel(rover_from_dict(d), load_terrain(BUMP))


def _lightest(m, n=24):
    lo, hi = m.kin.route(m.theta0)
    xs = np.linspace(lo, hi, n)
    lim = Limits.for_rover(m.rover, safety_factor=5.0, spring_part=None)
    prob = DesignProblem(m, [DesignVariable("D_x", 0.02, 0.003, 0.04)], xs, SPEED, lim,
                         extras=("mass",))
    res = prob.solve({"mass": 1.0, "energy": 0.01}, tol=1e-8, max_iter=200)
    assert res.success, res.status
    met, _, _ = evaluate_design(m, res.theta, SPEED, (lo, hi), 10 * n, lim, checks=prob.checks,
                                c0=res.solution.C[0], friction_needed=False)
    return res, met


def test_lightest_upper_rocker_tube_that_holds():
    """The upper rocker's tube diameter as a design variable (no motor acts on it): the
    lightest rover whose rocker keeps yield / 5 sits where its stress binds, and the fine
    re-run finds the same margin to the nodes' spacing."""
    res, met = _lightest(_sized("upper_rocker"))
    D = res.design["D_x"]
    assert 0.003 < D < 0.02  # thinner, and not at its bound: the stress holds it
    assert any(b.startswith("stress upper_rocker") for b in res.binding)
    assert abs(met.structural_margin) < 0.05
    assert res.objectives["mass"] < 32.0


def test_the_rerun_loads_a_motor_carrying_link_with_the_controllers_torques():
    """The fork carries wheel 4's motor, whose reaction bends it: the NLP meets its stress
    with a torque split of its own, the re-run loads it with the least-loss traction QP's
    (which knows no stresses) and reports the excess, so such a design is not verified
    (docs/model.md §17.4)."""
    res, met = _lightest(_sized("fork"))
    assert any(b.startswith("stress fork") for b in res.binding)
    assert met.structural_margin < -0.1
    assert not met.feasible
    assert any("stress at fork" in v for v in met.violations)


def test_inspect_reports_the_structure(built):
    from rover_opt.analysis.state import inspect_state
    from rover_opt.rover.stress import link_stresses_at

    out = inspect_state(built, 0.1)
    st = out["structure"]
    assert st["mass_kg"] == pytest.approx(32.0, rel=1e-12)
    assert sum(st["links_kg"].values()) == pytest.approx(st["structure_mass_kg"], rel=1e-12)
    assert 1.0 < st["structure_mass_kg"] < 1.6
    c = built.kin.assemble(0.1, built.theta0)
    res = link_stresses_at(built, c, built.rover.drive.speed)
    assert st["least_margin_to_yield"] == pytest.approx(res.least_margin, rel=1e-9)
    assert st["worst_section"]["stress_MPa"] == pytest.approx(res.worst.stress / 1e6, rel=1e-9)
    # A rover without a structure has no such entry.
    plain = RoverModel(load_rover(ROOT / "configs" / "cedra.yaml"), load_terrain(BUMP))
    assert "structure" not in inspect_state(plain, 0.1)


def _built_study(tmp_path, rover_change=None, study_change=None):
    import yaml

    d = yaml.safe_load(BUILT.read_text())
    if rover_change:
        rover_change(d)
    rp = tmp_path / "rover.yaml"
    rp.write_text(yaml.safe_dump(d))
    s = yaml.safe_load((ROOT / "studies" / "cedra_built.yaml").read_text())
    s["rover"], s["terrain"] = str(rp), str(BUMP)
    if study_change:
        study_change(s)
    sp = tmp_path / "study.yaml"
    sp.write_text(yaml.safe_dump(s))
    return sp


def _sections(**kw):
    def change(d):
        d["structure"]["sections"]["tube20"].update(kw)
    return change


def _mass_only(d):
    for name in d["structure"]["sections"]:
        d["structure"]["sections"][name] = {"mass_per_length": 0.5}
    for ln in d["structure"]["links"].values():
        ln.pop("material", None)


@pytest.mark.parametrize("rover_change, study_change, msg", [
    # A wall that is fine at the start and negative (or past outer/2) at a bound of l12.
    (_sections(wall="l12-0.095"), None,
     r"design\.l12\.lower: at l12 = 0\.07 the rover is impossible: structure\.sections\.tube20"),
    (lambda d: d["parameters"].update(t_w=0.0015) or _sections(wall="t_w")(d),
     lambda s: s["design"].update(t_w={"lower": 0.0005, "upper": 0.02}),
     r"design\.t_w\.upper: at t_w = 0\.02 the rover is impossible"),
    (lambda d: d["springs"][0]["part"].update(max_force="k-400"), None,
     r"design\.k\.lower: at k = 350 the rover is impossible: springs\[0\]\.part\.max_force"),
    (None, lambda s: s["constraints"].update(mass={"max": 10}) or s["design"].clear()
     or s["design"].update(k={"lower": 400, "upper": 600}),
     r"constraints\.mass\.max: the rover's mass \(32 kg\) depends on no free parameter.*above "
     r"10 kg"),
    (_mass_only, None, r"constraints\.structure: the rover 'cedra_built' has only "
                       r"mass-per-length sections"),
    (lambda d: d["springs"][0].pop("part"), None,
     r"constraints\.spring_part: no spring of the rover 'cedra_built' has a part"),
    (lambda d: d["springs"][0]["part"].update(max_compression="2*l0"), None,
     r"springs\[0\]\.part\.max_compression: must be below the free length"),
    (lambda d: d["springs"][0]["part"].update(max_compression=0.0), None,
     r"springs\[0\]\.part: max_extension and max_compression are both 0"),
    (lambda d: d["springs"][0].update(initial_tension=200.0), None,
     r"springs\[0\]\.initial_tension: must be below the part's max_force \(150 N\)"),
    (lambda d: d["motors"].update(friction_torque=7.0), None,
     r"motors\.friction_torque: must be below the stall torque \(6 N·m\)"),
    (lambda d: d["motors"].update(viscous_friction=1.0), None,
     r"motors\.viscous_friction: must be below stall_torque / no_load_speed"),
])
def test_what_a_design_costs_refuses_what_cannot_be_built(tmp_path, capsys, rover_change,
                                                            study_change, msg):
    from rover_opt.cli import main

    p = _built_study(tmp_path, rover_change, study_change)
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    import re
    assert re.search(msg, err), err


def test_mass_objective_needs_a_mass_that_moves(tmp_path, capsys):
    import yaml

    from rover_opt.cli import main

    s = yaml.safe_load((ROOT / "studies" / "cedra_energy.yaml").read_text())
    s["rover"], s["terrain"] = str(ROOT / "configs" / "cedra.yaml"), str(BUMP)
    s["objective"] = {"mass": 1.0}
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(s))
    assert main(["check", str(p)]) == 2
    assert "objective.mass: the rover's mass (32 kg) depends on no free parameter" in \
        capsys.readouterr().err


def test_stress_rows_only_near_their_limit_by_default(built):
    """'near': sections within half of their allowable stress at the start get rows (and
    the nodes pin-force unknowns), others none; the re-run still checks all of them."""
    lo, hi = built.kin.route(built.theta0)
    xs = np.linspace(lo, hi, 8)
    vs = [DesignVariable("k", 500.0, 400.0, 600.0)]
    counts = {}
    for sf in (2.0, 10.0):
        lim = Limits.for_rover(built.rover, safety_factor=sf, spring_part=None)
        prob = DesignProblem(built, vs, xs, SPEED, lim)
        rows = [nm for nm in prob.nodes.ineq_names if nm.startswith("stress ")]
        counts[sf] = (len(rows), prob.layout["F"].stop - prob.layout["F"].start)
        everything = DesignProblem(built, vs, xs, SPEED, lim, stress="all")
        n_all = sum(nm.startswith("stress ") for nm in everything.nodes.ineq_names)
        assert len(rows) <= n_all
    # At yield / 2 every section has a margin above 0.8: no rows, no pin unknowns.
    assert counts[2.0] == (0, 0)
    # At yield / 10 the most loaded sections (about 21 MPa at the start, of 27.6) come within
    # half of it.
    assert 0 < counts[10.0][0] < n_all and counts[10.0][1] == 18
    with pytest.raises(ValueError, match="'all' or 'near'"):
        DesignProblem(built, vs, xs, SPEED, Limits.for_rover(built.rover, safety_factor=2.0),
                      stress="some")
