"""Issue 26: the MuJoCo validation on a sharp step (docs/model.md §13): both sides roll on the
same rounded ground, the tyre's stiffness and damping, the speed loop's anti-windup and the
feed-forward looked up by where the rover is."""

import math

import numpy as np
import pytest
import yaml

from rover_opt import RoverModel, load_rover, load_terrain, rover_from_dict
from rover_opt.core.errors import ConfigError
from rover_opt.export.mujoco_drive import Plan, SpeedLoop, first_contacts, outside_windows
from rover_opt.rover.dynamics import GRAVITY
from tests.common import ROOT

CONFIGS = ROOT / "configs"


def _cedra(**wheel):
    d = yaml.safe_load((CONFIGS / "cedra.yaml").read_text())
    for k, v in wheel.items():
        if v is None:
            d["wheel"].pop(k, None)
        else:
            d["wheel"][k] = v
    return d


# ---- the tyre key ---------------------------------------------------------------------------

def test_the_reference_states_its_tyre():
    t = load_rover(CONFIGS / "cedra.yaml").tyre
    assert (t.stiffness, t.damping) == (1.0e5, 1000.0)
    assert rover_from_dict(_cedra(stiffness=None, damping=None), "r.yaml").tyre is None


BAD_TYRES = [
    ({"damping": None}, r"r\.yaml: wheel\.damping: must be given with wheel\.stiffness"),
    ({"stiffness": None}, r"r\.yaml: wheel\.stiffness: must be given with wheel\.damping"),
    ({"stiffness": -5.0}, r"wheel\.stiffness: .*1000"),
    ({"stiffness": 10.0}, r"wheel\.stiffness: .*1000"),
    ({"stiffness": 1e12}, r"wheel\.stiffness: .*1e\+?0?8"),
    ({"stiffness": "soft"}, r"wheel\.stiffness: must be a number"),
    ({"stiffness": float("nan")}, r"wheel\.stiffness"),
    ({"damping": -1.0}, r"wheel\.damping: .*0"),
    ({"damping": [1, 2]}, r"wheel\.damping: must be a number"),
    ({"camber": 0.1}, r"wheel\.camber: unknown key"),
]


@pytest.mark.parametrize("wheel,msg", BAD_TYRES)
def test_bad_tyre_values_are_one_line_errors(wheel, msg):
    with pytest.raises(ConfigError, match=msg) as e:
        rover_from_dict(_cedra(**wheel), "r.yaml")
    assert "\n" not in str(e.value)


# ---- the feed-forward by position, the speed loop --------------------------------------------

def test_the_plan_is_looked_up_where_the_rover_is():
    """A rover lagging behind the clock gets the torques of the place its reference wheel is
    at (found on the planar path), not those of where it should be by now."""
    from rover_opt.export.mujoco_contact import path_table

    model = RoverModel(load_rover(CONFIGS / "cedra.yaml"), load_terrain(CONFIGS / "step.yaml"))
    table = path_table(model, model.theta0, (-0.6, 0.4))
    # A wheel centre 1 mm off the path (along its normal) on the rounded edge of the step.
    i = int(np.argmin(np.abs(table.s + 0.10)))
    c = table.O[i] + 1e-3 * table.normal[i]
    s, g, nrm, _ = table.project(c[None, :])
    assert s[0] == pytest.approx(table.s[i], abs=2e-5)
    assert nrm[0] @ table.normal[i] == pytest.approx(1.0, abs=1e-8)
    assert abs(nrm[0, 0]) > 0.5                            # the edge: a tilted normal
    # The contact plane's depth is the wheel's distance below the path: here 1 mm above.
    assert (c - g[0]) @ nrm[0] - table.radius == pytest.approx(1e-3, abs=1e-6)
    # A plan over the route: the torque rises along it. The clock says 0.3 m (1.5 s at
    # 0.2 m/s), the rover is at s[0]: the plan's value is the one at s[0].
    s_ref = np.linspace(-0.5, 0.3, 801)
    sigma = s_ref - s_ref[0]
    plan = Plan(s_ref, sigma, {"tau": 2.0 + sigma})
    here = plan.sigma_at(float(s[0]))
    assert here == pytest.approx(float(s[0]) + 0.5, abs=1e-9)
    assert plan.at(here, "tau") == pytest.approx(2.0 + float(s[0]) + 0.5, abs=1e-9)
    assert plan.at(here, "tau") < plan.at(0.3 - s_ref[0], "tau") - 0.1


def test_the_speed_loop_does_not_wind_up_against_a_limit():
    loop = SpeedLoop(kp=3.0, ki=6.0, stall_torque=6.0)
    lim = np.full(3, 1.0)
    # Held back (error 0.2 m/s) with every motor at its limit: the integral stays at 0.
    for _ in range(1000):
        tau = loop.torques(0.2, np.full(3, 1.0), lim, 1e-3)
    assert loop.z == 0.0 and tau == pytest.approx(np.full(3, 1.6))
    # Free to act: it integrates, e·dt per step …
    for _ in range(100):
        loop.torques(0.2, np.zeros(3), np.full(3, 6.0), 1e-3)
    assert loop.z == pytest.approx(0.02, rel=1e-9)
    # … and |ki·z| stays within the stall torque.
    for _ in range(6000):
        loop.torques(0.2, np.full(3, -50.0), np.full(3, 6.0), 1e-3)
    assert loop.ki * loop.z == pytest.approx(6.0, rel=1e-12)
    # At the limit but pushed the other way (the error reverses): it unwinds.
    z0 = loop.z
    loop.torques(-0.1, np.full(3, 10.0), np.full(3, 1.0), 1e-3)
    assert loop.z == pytest.approx(z0 - 1e-4, rel=1e-9)


def test_first_contacts_are_the_rising_edges_of_each_wheels_tilt():
    sigma = np.linspace(0, 1, 11)
    tilt = np.zeros((11, 2))
    tilt[3:6, 0] = 0.5        # wheel 0 meets a feature at σ = 0.3
    tilt[0:2, 1] = 0.5        # wheel 1 starts on it (no first contact)…
    tilt[8:, 1] = 0.5         # … and meets another at σ = 0.8
    assert first_contacts(tilt, sigma, math.radians(1)) == pytest.approx([0.3, 0.8])
    keep = outside_windows(np.array([0.0, 0.95, 1.05, 1.2]), [1.0], 0.1)
    assert keep.tolist() == [True, False, False, True]


# ---- MuJoCo --------------------------------------------------------------------------------

mujoco = pytest.importorskip("mujoco")


def test_the_tyre_sinks_by_its_load_over_its_stiffness():
    """Settled on flat ground, every wheel's penetration (MuJoCo's contact distance) is its
    normal force over the stated stiffness, in both contact modes."""
    from rover_opt.export.mjcf import export_mujoco
    from rover_opt.export.mujoco_rig import Rig

    model = RoverModel(load_rover(CONFIGS / "cedra.yaml"), load_terrain(CONFIGS / "flat.yaml"))
    K = model.rover.tyre.stiffness
    for contact in ("planes", "ground"):
        rig = Rig(mujoco, model, export_mujoco(model, contact=contact))
        N = rig.settle()
        assert N.sum() == pytest.approx(32.0 * GRAVITY, rel=1e-3)
        depth = np.zeros(rig.nwp)
        for i in range(rig.d.ncon):
            con = rig.d.contact[i]
            k = max(rig.geom_to_wheel[con.geom[0]], rig.geom_to_wheel[con.geom[1]])
            depth[k] = max(depth[k], -con.dist)
        # The loads are 50–53 N, the depths 0.50–0.53 mm (measured to 2e-9 of N/K).
        assert depth == pytest.approx(N / K, rel=1e-6), contact


def test_a_tyre_on_a_mass_rings_as_its_spring_and_damper():
    """A 5 kg ball on the ground with the tyre's contact, 0.2 mm above its sag: the period and
    the log decrement are those of K and C on the mass m/(1 − d) (d: MuJoCo's impedance,
    which adds d/(1 − d)·m; docs/model.md §13.1): an analytic oscillator, not MuJoCo."""
    from rover_opt.export.mujoco_contact import TYRE_IMPEDANCE, tyre_contact
    from rover_opt.rover.description import Tyre

    m_b, K, C, dt = 5.0, 1e5, 100.0, 2e-4
    xml = f"""<mujoco><option timestep="{dt}" integrator="implicitfast" cone="elliptic"/>
      <worldbody><geom name="g" type="plane" size="1 1 .1" contype="0" conaffinity="0"/>
      <body name="b" pos="0 0 0.1"><joint type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{m_b}" diaginertia="1 1 1"/>
      <geom name="s" type="sphere" size="0.1" contype="0" conaffinity="0"/></body></worldbody>
      <contact><pair geom1="s" geom2="g" condim="1"/></contact></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.body_invweight0[1, 0] == pytest.approx(1 / m_b)
    m.pair_solref[0], m.pair_solimp[0] = tyre_contact(Tyre(K, C), m.body_invweight0[1, 0])
    d = mujoco.MjData(m)
    sag = m_b * GRAVITY / K
    d.qpos[0] = -sag + 2e-4
    z = []
    for _ in range(int(0.3 / dt)):
        mujoco.mj_step(m, d)
        z.append(d.qpos[0] + sag)
    z = np.array(z)
    peaks = [i for i in range(1, len(z) - 1) if z[i - 1] < z[i] >= z[i + 1] and z[i] > 0]
    mass = m_b / (1 - TYRE_IMPEDANCE)
    zeta = C / (2 * math.sqrt(K * mass))
    period = 2 * math.pi / (math.sqrt(K / mass) * math.sqrt(1 - zeta**2))
    assert np.diff(peaks).mean() * dt == pytest.approx(period, rel=0.01)   # measured 0.2 %
    decrement = 2 * math.pi * zeta / math.sqrt(1 - zeta**2)
    assert math.log(z[peaks[0]] / z[peaks[1]]) == pytest.approx(decrement, rel=0.02)


@pytest.fixture(scope="module")
def step_run():
    from rover_opt.export.mujoco_run import validate_mujoco

    model = RoverModel(load_rover(CONFIGS / "cedra.yaml"), load_terrain(CONFIGS / "step.yaml"))
    return validate_mujoco(model, speed=0.2)


def test_the_reference_on_the_step_holds(step_run):
    """The issue's goal: p90 ≤ 3 % of the weight, the speed within 0.05 m/s of the plan
    outside 0.1 s of every first contact (measured 0.07 %, 2 mm/s; before: 18 %, 0.53 m/s)."""
    s = step_run.summary
    assert s["reached_end"] and s["planar_qp_feasible_everywhere"]
    assert s["contact"] == "planes" and s["tyre"]["stiffness_N_m"] == 1.0e5
    e = s["normal_force_error_pct_of_weight"]
    assert e["p90"] <= 3.0 and e["p99"] <= 3.0 and e["max"] <= 5.0  # measured 0.07, 0.23, 1.1
    assert len(s["first_contacts_s"]) >= 3  # w3, w2, w1 meet the edge (w4 starts on it)
    assert s["speed_error_outside_contacts_max_m_s"] <= 0.05
    assert s["speed_error_max_m_s"] <= 0.05                  # measured 2 mm/s: even there
    assert s["max_slip_speed_m_s"] <= 5e-3                    # measured 3.0 mm/s
    assert s["pitch_error_max_deg"] < 0.5 and s["closure_error_max_m"] < 1e-3


def test_the_route_is_covered_at_the_planned_pace(step_run):
    """Looked up by position, the rover reaches the end in the planar time (within 2 %)."""
    ser, s = step_run.series, step_run.summary
    T = step_run.planar["sigma"].iloc[-1] / s["speed_m_s"]
    assert ser["t"].iloc[-1] == pytest.approx(T, rel=0.02)
    assert np.all(np.diff(ser["sigma"]) > -1e-4)             # never goes back by 0.1 mm


def test_no_spikes_at_the_seams_of_flat_ground(tmp_path):
    """Flat ground measured every 5 cm with a 2 µm zigzag: the exported ground is one box per
    5 cm. A wheel on a seam touches two boxes, which push twice as hard for the same depth:
    regularly spaced spikes in N (measured max 3.3 % of the weight). With a contact plane per
    wheel there are no seams: every physical wheel's load stays within 0.2 % of the weight of
    the planar one (measured 0.07 %)."""
    from rover_opt.export.mujoco_run import validate_mujoco

    x = np.arange(-3.0, 3.0001, 0.05)
    y = np.where(np.arange(len(x)) % 2 == 0, 0.0, 2e-6)
    (tmp_path / "ground.csv").write_text(
        "x,y\n" + "".join(f"{a:.4f},{b:.7f}\n" for a, b in zip(x, y, strict=True)))
    (tmp_path / "seams.yaml").write_text(
        "name: seams\nprofile: {file: ground.csv}\nroute: {start: -0.5, end: 0.5}\n")
    model = RoverModel(load_rover(CONFIGS / "cedra.yaml"), load_terrain(tmp_path / "seams.yaml"))
    boxes = validate_mujoco(model, speed=0.2, contact="ground")
    assert boxes.export.xml.count('name="ground_') >= 40          # 55 under the route
    assert boxes.summary["normal_force_error_pct_of_weight"]["max"] > 1.5
    s = validate_mujoco(model, speed=0.2).summary
    assert s["reached_end"] and s["contact"] == "planes"
    assert s["normal_force_error_pct_of_weight"]["max"] <= 0.2
    assert s["max_slip_speed_m_s"] <= 5e-3                    # measured 0.5 mm/s


@pytest.mark.slow
def test_the_reference_on_the_bump_keeps_its_numbers():
    """The reference crossing (its own test: p90 ≤ 2 %, slip p99 ≤ 5 mm/s) and, with the
    tyre, the slip maximum within 5 mm/s too (the rigid rear wheel's bounce made it 8.8 mm/s
    before)."""
    from rover_opt.export.mujoco_run import validate_mujoco

    model = RoverModel(load_rover(CONFIGS / "cedra.yaml"), load_terrain(CONFIGS / "bump.yaml"))
    s = validate_mujoco(model, speed=0.2).summary
    e = s["normal_force_error_pct_of_weight"]
    assert e["p90"] <= 0.38 and e["median"] <= 0.07           # measured 0.05 and 0.01
    assert s["max_slip_speed_m_s"] <= 5e-3                    # measured 1.8 mm/s
    assert s["speed_error_outside_contacts_max_m_s"] <= 0.05


@pytest.mark.slow
def test_the_course_design_on_the_step_holds(tmp_path):
    from rover_opt.design.study import run_study
    from rover_opt.export.mujoco_run import validate_mujoco

    res = run_study(ROOT / "studies" / "cedra_course.yaml", out=tmp_path / "s", progress=False)
    assert res.status == "optimal"
    model = RoverModel(load_rover(tmp_path / "s" / "design.yaml"),
                       load_terrain(CONFIGS / "step.yaml"))
    s = validate_mujoco(model, speed=0.2).summary
    assert s["reached_end"]
    assert s["normal_force_error_pct_of_weight"]["p90"] <= 3.0
    assert s["speed_error_outside_contacts_max_m_s"] <= 0.05
