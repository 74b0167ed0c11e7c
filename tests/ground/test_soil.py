"""Soil presets and files, and the Wong-Reece rigid wheel against closed forms, an independent
dense integration and finite differences."""

import math

import numpy as np
import pytest
import yaml

from rover_opt.core.errors import ArgumentError, ConfigError
from rover_opt.ground.soil import load_soil, presets, soil_from_dict
from rover_opt.ground.wheel_soil import (
    vertical_load_function,
    wheel_in_soil,
    wheel_soil_function,
)

R, B = 0.15, 0.1  # m: a small planetary rover wheel


def _soil(**kw):
    d = dict(n=1.1, k_c=990.0, k_phi=1528430.0, cohesion=0.0, friction_angle=0.0,
             shear_modulus=0.01, c1=0.0, c2=0.0)
    d.update(kw)
    return soil_from_dict(d, "<test>")


def test_presets_are_in_si_units():
    p = presets()
    assert set(p) == {"dry_sand", "lete_sand", "lunar_nominal", "mars_ssa", "soft_sand"}
    assert p["lete_sand"].k_phi == pytest.approx(5.301e6, rel=1e-12)
    assert p["dry_sand"].k_c == pytest.approx(990.0, rel=1e-12)
    assert p["lunar_nominal"].cohesion == pytest.approx(170.0, rel=1e-12)
    assert p["soft_sand"].k_phi == pytest.approx(2e5, rel=1e-12)
    assert all(s.source for s in p.values())


def test_a_soil_file_and_an_unknown_name(tmp_path):
    f = tmp_path / "my.yaml"
    f.write_text(yaml.safe_dump({"soil": {"n": 0.8, "k_c": 0, "k_phi": 1e6, "cohesion": 500,
                                          "friction_angle": 32, "shear_modulus": 0.02}}))
    s = load_soil(f)
    assert s.k_phi == pytest.approx(1e6, rel=1e-12) and s.c1 == pytest.approx(0.4, rel=1e-12)
    with pytest.raises(ArgumentError, match=r"unknown soil 'clay'.*dry_sand, lete_sand"):
        load_soil("clay")


BAD = [
    ({"n": 0}, r"soil\.n: must be > 0"),
    ({"n": 3.5}, r"soil\.n: must be > 0 and <= 3"),
    ({"k_c": -10}, r"soil\.k_c: must be in \[0, 1e\+09\]"),
    ({"k_phi": float("nan")}, r"soil\.k_phi: must be a finite number"),
    ({"friction_angle": 75}, r"soil\.friction_angle: must be in \[0, 60\] deg"),
    ({"shear_modulus": 0}, r"soil\.shear_modulus: must be in \[0\.001, 0\.5\] m"),
    ({"c1": 0.1, "c2": 0.2}, r"soil\.c2: must be <= c1"),
    ({"colour": "red"}, r"soil\.colour: unknown key"),
]


@pytest.mark.parametrize("change,msg", BAD)
def test_bad_soil_values_name_the_key(change, msg):
    d = dict(n=1.1, k_c=990.0, k_phi=1.5e6, cohesion=0.0, friction_angle=30.0,
             shear_modulus=0.01)
    d.update(change)
    with pytest.raises(ConfigError, match=msg):
        soil_from_dict(d, "f.yaml")


def test_bekker_static_sinkage():
    # φ = c = 0: no shear; c1 = c2 = 0: the normal stress of the entry side over [0, θ1],
    # the distribution Bekker's closed form approximates (a parabolic rim).
    soil = _soil()
    k, n, W = soil.modulus(B), soil.n, 30.0
    r = wheel_in_soil(soil, R, B, W, 0.0)
    z_bekker = (3 * W / ((3 - n) * k * B * math.sqrt(2 * R))) ** (2 / (2 * n + 1))
    assert r.sinkage_m == pytest.approx(z_bekker, rel=0.02)  # 0.95 % here
    # The exact integral W = b k R^(n+1) ∫0^θ1 (cos θ − cos θ1)^n cos θ dθ, by a dense
    # trapezoid in v with θ = θ1(1 − v^4) (smooth at the entry).
    th1 = r.entry_angle_rad
    v = np.linspace(0.0, 1.0, 400_001)
    th = th1 * (1 - v ** 4)
    f = (np.cos(th) - np.cos(th1)).clip(0) ** n * np.cos(th) * 4 * th1 * v ** 3
    W_exact = B * k * R ** (n + 1) * np.trapezoid(f, v)
    assert W_exact == pytest.approx(W, rel=1e-9)
    assert r.drawbar_pull_N == pytest.approx(-r.compaction_resistance_N, rel=1e-12)


def test_drawbar_pull_at_zero_slip_is_minus_the_compaction_resistance():
    # With θ_m = 0 the normal stress's horizontal part integrates to Bekker's R_c exactly;
    # what is left is the shear of zero slip, j ≤ R(θ1 − sin θ1), below
    # tan φ · j_max / K of the load.
    soil = _soil(k_c=0.0, k_phi=1.5e6, friction_angle=30.0, shear_modulus=0.05)
    r = wheel_in_soil(soil, R, B, 10.0, 0.0)
    th = r.entry_angle_rad
    bound = math.tan(math.radians(30)) * R * (th - math.sin(th)) / 0.05 * 10.0
    excess = r.drawbar_pull_N + r.compaction_resistance_N
    assert 0 < excess <= bound
    assert r.drawbar_pull_N == pytest.approx(-r.compaction_resistance_N, rel=0.05)


@pytest.mark.parametrize("name", ["dry_sand", "lete_sand", "lunar_nominal"])
def test_drawbar_pull_grows_with_slip_and_saturates(name):
    soil = presets()[name]
    s = np.linspace(0, 0.8, 17)
    dp = np.array([wheel_in_soil(soil, R, B, 100.0, v).drawbar_pull_N for v in s])
    assert np.all(np.diff(dp) > 0)
    # 0.6 → 0.8 against 0 → 0.2: 0.09 (dry sand), 0.12 (lunar), 0.38 (LETE: its shallow rut
    # shears less per unit slip); no saturation would be about 1.
    assert dp[-1] - dp[12] < 0.5 * (dp[4] - dp[0])
    assert all(wheel_in_soil(soil, R, B, 100.0, v).torque_Nm > 0 for v in (0.05, 0.4))
    br = wheel_in_soil(soil, R, B, 100.0, -0.2)
    assert br.drawbar_pull_N < -br.compaction_resistance_N and br.torque_Nm < 0


@pytest.mark.parametrize("name,braking_tol", [("dry_sand", 1e-6), ("lete_sand", 1e-6),
                                               ("mars_ssa", 1e-6), ("soft_sand", 1e-4)])
def test_the_quadrature_has_converged(name, braking_tol):
    # Braking in the soft sand (θ1 about 63°) reverses j inside the contact: a kink in τ(θ)
    # that the fixed grid resolves only to 4e-5 at s = -0.3.
    soil = presets()[name]
    for s in (-0.3, 0.0, 0.2, 0.8):
        a = np.array(wheel_soil_function(soil, 0.0, 32)(50.0, s, R, B), dtype=float).ravel()
        b = np.array(wheel_soil_function(soil, 0.0, 256)(50.0, s, R, B), dtype=float).ravel()
        scale = np.maximum(np.abs(b), 1e-3 * 50.0 * R)  # T near zero slip is near 0
        tol = braking_tol if s < 0 else 1e-6
        assert np.all(np.abs(a - b) <= tol * scale), (s, a, b)


def test_against_an_independent_dense_integration():
    # The stresses of DESIGN.md §12 written again on θ itself, integrated by the trapezoid
    # rule at the entry angle the Function found: the load comes back, and DP and T agree.
    soil, s, W = presets()["dry_sand"], 0.3, 80.0
    r = wheel_in_soil(soil, R, B, W, s)
    th1, n = r.entry_angle_rad, soil.n
    thm = (soil.c1 + soil.c2 * s) * th1
    k, tphi, K = soil.modulus(B), math.tan(math.radians(soil.friction_angle)), soil.shear_modulus
    front = np.linspace(thm, th1, 400_001)
    rear = np.linspace(0.0, thm, 400_001)
    W_, DP_, T_ = 0.0, 0.0, 0.0
    for th, star in ((front, front), (rear, th1 - th_rear(rear, thm, th1))):
        sig = k * R ** n * (np.cos(star) - np.cos(th1)).clip(0) ** n
        j = R * ((th1 - th) - (1 - s) * (np.sin(th1) - np.sin(th)))
        tau = (soil.cohesion + sig * tphi) * (1 - np.exp(-j / K))
        W_ += B * R * np.trapezoid(sig * np.cos(th) + tau * np.sin(th), th)
        DP_ += B * R * np.trapezoid(tau * np.cos(th) - sig * np.sin(th), th)
        T_ += B * R ** 2 * np.trapezoid(tau, th)
    assert W_ == pytest.approx(W, rel=1e-6)
    assert DP_ == pytest.approx(r.drawbar_pull_N, rel=1e-6)
    assert T_ == pytest.approx(r.torque_Nm, rel=1e-6)


def th_rear(th, thm, th1):
    """θ1 − θ* behind the peak: Wong-Reece's linear map of [0, θ_m] onto [θ_m, θ1]."""
    return th / thm * (th1 - thm)


def test_derivatives_match_central_differences():
    import casadi as ca
    F = wheel_soil_function(presets()["lete_sand"])
    x = np.array([80.0, 0.25, R, B])
    sym = ca.MX.sym("x", 4)
    out = ca.vertcat(*F(sym[0], sym[1], sym[2], sym[3]))
    jac = ca.Function("dF", [sym], [ca.jacobian(out, sym)])(x).full()
    for i, h in ((0, 1e-3), (1, 1e-5)):  # W, s
        e = np.zeros(4)
        e[i] = h
        fd = (np.array(F(*(x + e)), dtype=float).ravel()
              - np.array(F(*(x - e)), dtype=float).ravel()) / (2 * h)
        for o in (0, 2):  # DP, z
            assert jac[o, i] == pytest.approx(fd[o], rel=1e-5), (o, i)
    assert jac[0, 1] > 0 and jac[2, 0] > 0  # more slip, more pull; more load, more sinkage


def test_a_wheel_that_sinks_to_its_axle_is_refused():
    soil = presets()["soft_sand"]
    most = float(vertical_load_function(soil)(math.pi / 2, 0.2, R, B))
    with pytest.raises(ArgumentError, match=r"sinks the wheel to its axle") as e:
        wheel_in_soil(soil, R, B, 1.01 * most, 0.2)
    assert e.value.name == "load"
    r = wheel_in_soil(soil, R, B, 0.9 * most, 0.2)
    assert 1.0 < r.entry_angle_rad < math.pi / 2


def test_grousers_shear_at_their_tips():
    soil = presets()["dry_sand"]
    plain = wheel_in_soil(soil, R, B, 100.0, 0.3)
    lugs = wheel_in_soil(soil, R, B, 100.0, 0.3, grousers=(12, 0.01))
    assert lugs.drawbar_pull_N > plain.drawbar_pull_N
    assert lugs.torque_Nm == pytest.approx(plain.torque_Nm * (R + 0.01) / R, rel=0.2)
    none = wheel_in_soil(soil, R, B, 100.0, 0.3, grousers=(0, 0.01))
    assert none.drawbar_pull_N == pytest.approx(plain.drawbar_pull_N, rel=1e-12)
