"""A free speed profile (docs/model.md §8.7): its input checks, its interpolation, the NLP
against the constant-speed NLP and a hand argument, and a study's re-run against the Lagrange
multiplier formulation of the same motion."""

import json
import math

import numpy as np
import pandas as pd
import pytest
import yaml

from rover_opt import RoverModel, load_rover
from rover_opt.core.errors import ConfigError
from rover_opt.design.limits import Limits
from rover_opt.design.nlp import DesignProblem, DesignVariable
from rover_opt.design.speed import FreeSpeed, SpeedProfile, parse_speed
from rover_opt.design.study import load_study, run_study
from rover_opt.design.verify import TRACKING_TOL
from rover_opt.ground.terrain import FLAT
from rover_opt.ground.terrain_file import load_terrain
from rover_opt.rover.contact import LagrangeContact
from tests.common import BUMP, CEDRA, ROOT

STUDY = ROOT / "studies" / "cedra_energy_free_speed.yaml"


@pytest.mark.parametrize("raw, match", [
    ({"profile": "fast"}, r"speed\.profile: 'fast' is not a profile; allowed: constant, free"),
    ({"mean": 0.2}, r"speed\.profile: missing: a speed is a number"),
    ({"profile": "free", "mean": 0.2, "time": 5}, r"speed\.time: give mean or time"),
    ({"profile": "free", "mean": -0.2}, r"speed\.mean: must be in \[0\.001, 100\] m/s"),
    ({"profile": "free", "mean": 0.6}, r"speed\.mean: 0\.6 m/s is above speed\.max \(0\.5"),
    ({"profile": "free", "mean": 0.2, "min": 0.3}, r"speed\.min: 0\.3 m/s is above speed\.max"
                                                   r"|speed\.min: 0\.3 m/s is above speed\.mean"),
    ({"profile": "free", "max": 0.1, "min": 0.2}, r"speed\.min: 0\.2 m/s is above speed\.max"),
    ({"profile": "free", "mean": 0.2, "accel": 0}, r"speed\.accel: must be in"),
    ({"profile": "free", "mean": 0.2, "accel": float("nan")}, r"speed\.accel"),
    ({"profile": "free", "time": -3}, r"speed\.time: must be in"),
    ({"profile": "free", "ends": "cruise"}, r"speed\.ends: cruise .* needs mean or time"),
    ({"profile": "free", "mean": 0.2, "ends": "stop"}, r"speed\.ends: 'stop' is not allowed"),
    ({"profile": "free", "mean": 0.2, "jerk": 1}, r"speed\.jerk: unknown key; allowed: accel"),
    ({"profile": "constant", "max": 0.3}, r"speed\.max: a constant speed takes only mean"),
    ({"profile": "free", "mean": "fast"}, r"speed\.mean: must be a number"),
])
def test_bad_speed_settings_name_the_key(raw, match):
    with pytest.raises(ConfigError, match=match):
        parse_speed("s.yaml", raw, 0.2, 0.5, 1e-3, 100.0)


def test_speed_settings_defaults():
    u, p = parse_speed("s.yaml", {"profile": "free", "mean": 0.2}, 0.2, 0.5, 1e-3, 100.0)
    assert u == 0.2 and p == FreeSpeed(0.2, None, 0.5, 0.05, 0.2, "cruise")
    assert p.target_time(3.0) == pytest.approx(15.0)
    u, p = parse_speed("s.yaml", {"profile": "free"}, 0.2, 0.5, 1e-3, 100.0)
    assert p.target_time(3.0) is None and p.ends == "free"
    # with the time free a solve starts at the drive speed, not at the top of the band
    assert u == 0.2 and p.start_speed(3.0, u) == 0.2
    assert parse_speed("s.yaml", 0.3, 0.2, 0.5, 1e-3, 100.0) == (0.3, None)
    assert parse_speed("s.yaml", {"profile": "constant", "mean": 0.25}, 0.2, 0.5, 1e-3,
                       100.0) == (0.25, None)


def _study(tmp_path, **change):
    d = yaml.safe_load(STUDY.read_text())
    d.update({"rover": str(CEDRA), "terrain": str(BUMP), **change})
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


@pytest.mark.parametrize("change, match", [
    ({"objective": "traversal_time"}, r"objective\.traversal_time: needs a free speed whose "
                                      r"time is free"),
    ({"speed": 0.2, "objective": {"energy": 1, "traversal_time": 1}},
     r"objective\.traversal_time: needs a free speed"),
    ({"speed": 0.2, "design": {}}, r"design: needs at least one free parameter .* or a free "
                                   r"speed profile"),
    ({"terrain": None, "terrains": [{"file": str(BUMP)}]},
     r"speed\.profile: a free speed profile is for one terrain"),
    ({"design": {"r": {"lower": 0.09, "upper": 0.11}}},
     r"design\.r: the wheel radius cannot be free with a free speed profile"),
    ({"design": {}, "speed": {"profile": "Free", "mean": 0.2}},
     r"speed\.profile: 'Free' is not a profile"),
    ({"speed": {"profile": "free", "mean": 0.2, "min": 0.2, "max": 0.2}},
     r"speed\.min: 0\.2 m/s is within the back-off of speed\.max .* of solver\.backoff"),
    ({"speed": {"profile": "free", "max": 0.2, "min": 0.19}},
     r"speed\.min: .* band \[0\.2052, 0\.184\] m/s .* quick\.backoff"),
    ({"speed": {"profile": "free", "mean": 0.5}}, r"speed\.mean: 0\.5 m/s is outside "
                                                  r"\[0\.1275, 0\.49\] m/s"),
    ({"speed": {"profile": "free", "time": 0.5}},
     r"speed\.time: 0\.5 s over the 3\.55 m route is a mean of 7\.09 m/s, outside"),
    ({"speed": {"profile": "free", "max": 10}}, r"speed\.max: 10 m/s is above the rover's "
                                                r"drive\.top_speed \(0\.5 m/s\)"),
    ({"speed": {"profile": "free", "mean": 0.002}},
     r"speed\.min: 0\.001 m/s may take up to 3546 s over the 3\.55 m route; at most 600 s"),
])
def test_bad_free_speed_studies(tmp_path, change, match):
    with pytest.raises(ConfigError, match=match):
        load_study(_study(tmp_path, **change))


def test_profile_between_nodes_is_the_trapezoid_rows_profile():
    """Between nodes d(u²)/ds is linear and u² its integral: where the nodes satisfy the NLP's
    trapezoid rows, the profile is continuous at every node and its derivative is d(u²)/ds."""
    rng = np.random.default_rng(3)
    xs = np.sort(rng.uniform(-1, 1, 9))
    bp = rng.normal(0, 0.1, 9)
    b = 0.25 + np.concatenate([[0.0], np.cumsum(0.5 * (bp[1:] + bp[:-1]) * np.diff(xs))])
    p = SpeedProfile(xs, b, bp)
    left, _ = p.values(xs[1:] - 1e-12)
    assert np.allclose(left, b[1:], atol=1e-10)
    val, der = p.values(xs)
    assert np.allclose(val, b, atol=1e-15) and np.allclose(der, bp, atol=1e-15)
    x = np.linspace(xs[0] + 1e-3, xs[-1] - 1e-3, 200)
    h = 1e-6
    fd = (p.values(x + h)[0] - p.values(x - h)[0]) / (2 * h)
    assert np.allclose(fd, p.values(x)[1], atol=1e-6)
    u, udot = p.at(x, np.full(x.size, 0.8))
    assert np.allclose(u**2, p.values(x)[0]) and np.allclose(udot, 0.4 * p.values(x)[1])


def _bump_problem(profile, nodes=16):
    m = RoverModel(load_rover(CEDRA), load_terrain(BUMP))
    lo, hi = m.kin.route(m.theta0)
    vs = [DesignVariable(n, m.param(n), 0.85 * m.param(n), 1.15 * m.param(n))
          for n in ("l2", "l5", "k")]
    lim = Limits.for_rover(m.rover, N_min=1.6, mu=0.588)
    return DesignProblem(m, vs, np.linspace(lo, hi, nodes), 0.2, lim, profile)


def test_profile_forced_constant_reproduces_the_constant_speed_optimum():
    """With u held at 0.2 m/s (min = max), the free-profile NLP is the constant-speed NLP with
    more unknowns: the same optimum, to the solver's tolerance."""
    const = _bump_problem(None).solve({"energy": 1.0}, tol=1e-9)
    fixed = _bump_problem(FreeSpeed(0.2, None, 0.2, 0.2, 1.0)).solve({"energy": 1.0}, tol=1e-9)
    assert const.success and fixed.success
    assert fixed.objectives["energy"] == pytest.approx(const.objectives["energy"], rel=1e-6)
    for n in ("l2", "l5", "k"):
        assert fixed.design[n] == pytest.approx(const.design[n], rel=1e-5), n
    assert np.allclose(fixed.solution.u, 0.2, rtol=1e-12)
    assert np.abs(fixed.solution.profile.bp).max() < 1e-7
    free = _bump_problem(FreeSpeed(0.2, None, 0.5, 0.05, 0.2)).solve({"energy": 1.0}, tol=1e-8)
    # It contains the constant profile: never worse, and here much better.
    assert free.success and free.objectives["energy"] < 0.8 * const.objectives["energy"]
    assert free.objectives["traversal_time"] == pytest.approx(
        const.objectives["traversal_time"], rel=1e-8)


def test_flat_ground_fixed_time_optimal_profile_is_constant(cedra):
    """On flat ground W = K = N = 0, so eq. 54 is E·τ = M·u̇ and the copper loss ∫c·Σ τ²/n dt
    is ≥ 0 with equality only for u̇ ≡ 0; with the time fixed, the optimum is the constant
    speed length/T (convexity), found from a start that is not constant."""
    m = RoverModel(cedra, FLAT)
    lo, hi = m.kin.route(m.theta0)
    xs = np.linspace(lo, hi, 15)
    prof = FreeSpeed(0.2, None, 0.5, 0.05, 0.5)
    pr = DesignProblem(m, [], xs, 0.2, Limits.for_rover(cedra), prof)
    x0, L = pr.x0(), pr.layout
    X = x0[:-1].reshape(len(xs), L.size)
    ph = np.pi * (xs - xs[0]) / (xs[-1] - xs[0])
    X[:, L["u2"]] = (0.04 * (1 + 0.3 * np.sin(ph)))[:, None]
    X[:, L["du2"]] = (0.04 * 0.3 * np.cos(ph) * np.pi / (xs[-1] - xs[0]))[:, None]
    x0 = np.concatenate([X.ravel(), x0[-1:]])
    res = pr.solve({"energy": 1.0}, tol=1e-10, x0=x0)
    assert res.success
    u = res.solution.u
    assert np.ptp(u) < 1e-6 and u.mean() == pytest.approx(0.2, rel=1e-9)
    assert res.objectives["energy"] < 1e-10
    assert res.objectives["traversal_time"] == pytest.approx(pr.target_time, rel=1e-9)


@pytest.mark.slow
def test_free_profile_study_is_verified_against_the_lagrange_formulation(tmp_path):
    """The shipped free-profile study (quick settings): optimal, no worse than its own design
    at the constant speed of the same time, and its re-run's u̇ and ground forces equal the
    Lagrange-multiplier formulation's at the states (eq. 54 with u̇ ≠ 0, independently)."""
    res = run_study(STUDY, out=tmp_path / "run", quick=True, progress=False)
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert res.status == "optimal", s["verification_violations"]
    sp = s["speed_profile"]
    assert s["optimized"]["energy_J"] <= sp["constant_speed_same_time"]["energy_J"]
    assert s["traversal_time_s"] == pytest.approx(sp["target_time_s"], rel=0.02)
    assert sp["speed_max_m_s"] > 1.5 * sp["speed_min_m_s"]  # it is not constant
    tr = sp["tracking"]
    assert tr["reached_end"] and tr["within_tolerance"] and tr["events"] == []
    assert tr["max_speed_error_m_s"] <= TRACKING_TOL
    for f in ("series_optimized.csv", "series_constant_speed.csv", "series_forward.csv",
              "speed_profile.png"):
        assert (tmp_path / "run" / f).stat().st_size > 0, f
    df = pd.read_csv(tmp_path / "run" / "series_optimized.csv")
    assert {"u", "udot", "t"} <= set(df.columns)
    # u̇ of the series is the time derivative of its u (central differences in t).
    t, u = df["t"].to_numpy(), df["u"].to_numpy()
    # (to the differences' error where u̇ has a kink at a node: ü·Δt/4 ≈ 7e-3 m/s² here; a
    # u̇ off by the path's g_s, up to 1.27, would be off by 0.05)
    err = np.abs(np.gradient(u, t) - df["udot"].to_numpy())[5:-5]
    assert err.max() < 1e-2 and np.median(err) < 1e-3
    model, (route, _) = res.runs.model, res.runs.optimized
    lg = LagrangeContact(model)
    wn = model.rover.wheel_names
    ud = df["udot"].to_numpy()
    weight = 32.0 * 9.81
    for i in np.linspace(0, len(df) - 1, 25).round().astype(int):
        tau = df.loc[i, [f"tau_{w}" for w in wn]].to_numpy(float)
        ref = lg.solve(route.C[i], u[i], tau, res.design.theta)
        assert ref.udot == pytest.approx(ud[i], abs=1e-7), i
        assert np.allclose(ref.N, df.loc[i, [f"N_{w}" for w in wn]].to_numpy(float),
                           atol=1e-6 * weight)
        assert np.allclose(ref.f, df.loc[i, [f"f_{w}" for w in wn]].to_numpy(float),
                           atol=1e-6 * weight)
    assert math.isfinite(s["optimized"]["traversal_time_s"])


@pytest.mark.slow
def test_energy_against_traversal_time_front(tmp_path):
    """A Pareto sweep may use the traversal time as an axis: energy falls as the time allowed
    grows (the profile alone free, quick settings, three points)."""
    from rover_opt.design.sweep import run_pareto

    d = yaml.safe_load((ROOT / "studies" / "cedra_energy_time.yaml").read_text())
    d.update({"rover": str(CEDRA), "terrain": str(BUMP), "design": {}, "name": "et"})
    # 60 nodes: at 30, the crest's N·u² at 0.45 m/s outruns the motors between nodes
    d["quick"]["nodes"] = 60
    p = tmp_path / "et.yaml"
    p.write_text(yaml.safe_dump(d))
    res = run_pareto(p, ("energy", "traversal_time"), 3, out=tmp_path / "front", quick=True,
                     progress=False)
    f = res.front.sort_values("traversal_time_s")
    assert res.success, f[["status", "energy_J", "traversal_time_s"]]
    assert f["traversal_time_s"].is_monotonic_increasing
    assert np.all(np.diff(f["energy_J"].to_numpy()) < 0)
    # a short front: the least energy is already fast (8.8 s against 8.2 s at the fastest,
    # 12 % more energy there), since copper loss grows with the time spent climbing
    assert f["traversal_time_s"].iloc[-1] > 1.04 * f["traversal_time_s"].iloc[0]
    assert f["energy_J"].iloc[0] > 1.05 * f["energy_J"].iloc[-1]
    assert (tmp_path / "front" / "front.png").stat().st_size > 0


def test_traversal_time_sweep_needs_a_free_time(tmp_path):
    from rover_opt.design.sweep import run_pareto

    with pytest.raises(ConfigError, match=r"speed: a traversal_time sweep needs a free speed "
                                          r"profile whose time is free"):
        run_pareto(STUDY, ("energy", "traversal_time"), 3, out=tmp_path / "f", quick=True,
                   progress=False)
