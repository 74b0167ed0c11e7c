"""Obstacle courses: ground features, the envelope pre-processor, μ_req and climbing, each
against an independent derivation (circle geometry, rigid-body statics, the traction QP)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rover_opt.analysis.climb import climb_height
from rover_opt.analysis.friction import FrictionSolver, friction_profile
from rover_opt.core.errors import ConfigError
from rover_opt.ground.envelope import Envelope
from rover_opt.ground.features import Bump, Step
from rover_opt.ground.terrain import Terrain
from rover_opt.ground.terrain_file import load_terrain, terrain_from_dict
from rover_opt.rover.dynamics import RoverModel
from rover_opt.rover.rover_file import load_rover
from tests.common import ROOT

CART = ROOT / "tests" / "data" / "cart.yaml"
R = 0.1


# ---- the envelope against circle geometry ------------------------------------------------------

def test_envelope_of_a_low_step_is_a_kink_then_an_arc_about_the_edge():
    H = 0.05
    e = Envelope(np.array([-1, 0, 0, 1.0]), np.array([0, 0, H, H]), R)
    assert [p.kind for p in e.pieces] == ["line", "arc", "line"]
    # The wheel meets the edge (0, H) where its centre, at height r, is r from the edge.
    x_meet = -math.sqrt(R**2 - (R - H) ** 2)
    assert e.pieces[0].x1 == pytest.approx(x_meet, abs=1e-12)
    (k,) = e.kinks
    # Before: along the ground; after: perpendicular to the radius from the edge.
    n_after = np.array([x_meet, R - H]) / R
    assert np.allclose(k.t_in, [1, 0], atol=1e-12)
    assert np.allclose(k.t_out, [n_after[1], -n_after[0]], atol=1e-12)
    assert k.angle == pytest.approx(math.acos(1 - H / R), abs=1e-12)
    S = e.sample(1e-3)
    arc = S["piece"] == 1
    assert np.allclose(np.hypot(S["O"][0, arc], S["O"][1, arc] - H), R, atol=1e-12)
    assert np.allclose(S["contact"][:, arc], [[0.0], [H]], atol=1e-12)


def test_envelope_of_a_wall_rises_on_a_vertical_line():
    H = 0.25
    e = Envelope(np.array([-1, 0, 0, 1.0]), np.array([0, 0, H, H]), R)
    assert [p.kind for p in e.pieces] == ["line", "wall", "arc", "line"]
    wall = e.pieces[1]
    assert (wall.x0, wall.x1) == (pytest.approx(-R), pytest.approx(-R))
    assert (wall.y0, wall.y1) == (pytest.approx(R), pytest.approx(H))
    S = e.sample(1e-3)
    on = S["piece"] == 1
    # The contact is on the wall at the centre's height; the normal points back.
    assert np.allclose(S["contact"][0, on], 0.0, atol=1e-12)
    assert np.allclose(S["contact"][1, on], S["O"][1, on], atol=1e-12)
    assert np.allclose(S["n"][:, on], [[-1.0], [0.0]])
    assert len(e.kinks) == 1 and e.kinks[0].angle == pytest.approx(math.pi / 2)
    # Total length: flat, wall, quarter circle, flat.
    assert e.lengths.sum() == pytest.approx((1 - R) + (H - R) + math.pi * R / 2 + 1, abs=1e-12)


def test_envelope_bridges_a_dip_narrower_than_the_wheel():
    w = 0.1  # a 10 cm slot 10 cm deep: the wheel rests on both edges
    e = Envelope(np.array([-1, 0, 0, w, w, 1]), np.array([0, 0, -0.1, -0.1, 0, 0]), R)
    kinds = [p.kind for p in e.pieces]
    assert kinds == ["line", "arc", "arc", "line"]
    (k,) = e.kinks
    # The bridge: equidistant from both edges, at r from each.
    assert k.point[0] == pytest.approx(w / 2, abs=1e-12)
    assert k.point[1] == pytest.approx(math.sqrt(R**2 - (w / 2) ** 2), abs=1e-12)


def test_envelope_of_a_sampled_bump_is_its_offset_path():
    T = Terrain((Bump(0.225, 0.225),))
    x = np.linspace(-1.2, 1.2, 4801)
    e = Envelope(x, T.heights(x), R)
    S = e.sample(2e-4)
    f = T.profile_function()
    xs = np.linspace(-1.0, 1.0, 401)
    y, dy, _ = (np.asarray(v).ravel() for v in f(xs.reshape(1, -1)))
    O = np.stack([xs - R * dy / np.sqrt(1 + dy**2), y + R / np.sqrt(1 + dy**2)])
    # The envelope of the polyline (sampled every 0.5 mm) at the offset points' abscissas.
    assert np.all(np.diff(S["O"][0]) > 0)
    assert np.abs(np.interp(O[0], S["O"][0], S["O"][1]) - O[1]).max() < 2e-6


# ---- ground files -------------------------------------------------------------------------------

def test_step_ramp_sine_and_rough_heights():
    T = terrain_from_dict({"features": [
        {"type": "step", "height": 0.1, "at": 1.0},
        {"type": "ramp", "from": 2.0, "to": 3.0, "height": -0.1},
        {"type": "sine", "amplitude": 0.02, "wavelength": 0.5, "from": 4.0, "to": 5.0},
        {"type": "rough", "from": 6.0, "to": 8.0, "class": "C", "seed": 7}]})
    h = T.heights(np.array([0.5, 1.0, 2.5, 3.5, 4.125, 6.0, 8.0, 9.0]))
    assert h[:5] == pytest.approx([0.0, 0.1, 0.05, 0.0, 0.02], abs=1e-12)
    assert h[5:] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert T.heights(np.array([1.0]), side=-1)[0] == 0.0
    again = terrain_from_dict({"features": [
        {"type": "rough", "from": 6.0, "to": 8.0, "class": "C", "seed": 7}]})
    xs = np.linspace(6, 8, 101)
    assert np.array_equal(again.heights(xs), T.heights(xs))   # same seed, same ground
    other = terrain_from_dict({"features": [
        {"type": "rough", "from": 6.0, "to": 8.0, "class": "C", "seed": 8}]})
    assert not np.allclose(other.heights(xs), T.heights(xs))
    # ISO 8608: each class has 4 times the PSD of the one before, so twice the RMS.
    rms = {c: float(np.std(terrain_from_dict({"features": [
        {"type": "rough", "from": 0, "to": 20, "class": c, "seed": 3}]}).heights(
            np.linspace(0, 20, 4001)))) for c in "BC"}
    assert rms["C"] / rms["B"] == pytest.approx(2.0, rel=1e-9)
    given = terrain_from_dict({"features": [
        {"type": "rough", "from": 0, "to": 2, "rms": 0.01, "correlation_length": 0.1,
         "seed": 1}]})
    g = given.features[0].grid()
    assert float(np.sqrt(np.mean(given.heights(g) ** 2))) == pytest.approx(0.01, rel=1e-9)


def test_profile_csv_with_a_wall(tmp_path):
    (tmp_path / "g.csv").write_text("x,y\n-1,0\n0,0\n0,0.15\n1,0.15\n")
    (tmp_path / "t.yaml").write_text("name: wall\nprofile: {file: g.csv}\n")
    T = load_terrain(tmp_path / "t.yaml")
    assert T.heights(np.array([0.0]), -1)[0] == 0.0 and T.heights(np.array([0.0]))[0] == 0.15
    assert T.heights(np.array([-5.0, 5.0])) == pytest.approx([0.0, 0.15])
    e = T.wheel_path(R, (-1.0, 1.0)).envelope
    assert [p.kind for p in e.pieces] == ["line", "wall", "arc", "line"]


BAD_PROFILES = [
    ("x,y\n0,0\n", r"g\.csv: <file>: has 1 point\(s\)"),
    ("x,y\n0,0\n1,0\n0.5,0\n", r"g\.csv: row 4: x must not decrease"),
    ("0,0\n1,nan\n", r"g\.csv: row 2: must be finite numbers"),
    ("0,0\n1,0,3\n", r"g\.csv: row 2: must have 2 columns"),
    ("0,0\n1,0\n1,1\n1,2\n", r"g\.csv: row 4: three rows at x = 1 m"),
    ("0,0\n1,abc\n", r"g\.csv: row 2: not numbers"),
    ("0,0\n1,50\n", r"g\.csv: row 2: \|x\| must be <= 1000 m and \|y\| <= 10 m"),
]


@pytest.mark.parametrize("text,msg", BAD_PROFILES)
def test_bad_profiles_are_one_line_errors(tmp_path, text, msg):
    (tmp_path / "g.csv").write_text(text)
    (tmp_path / "t.yaml").write_text("profile: {file: g.csv}\n")
    with pytest.raises(ConfigError, match=msg):
        load_terrain(tmp_path / "t.yaml")


BAD_FEATURES = [
    ({"type": "step", "height": 0, "at": 0}, r"features\[0\]\.height: must not be 0"),
    ({"type": "step", "height": 0.1}, r"features\[0\]\.at: missing"),
    ({"type": "step", "height": 0.1, "at": 0, "corner_radius": -0.01},
     r"corner_radius: must be in \[0, 10\]"),
    ({"type": "ramp", "from": 1, "to": 1, "height": 0.1}, r"features\[0\]\.to: must be greater"),
    ({"type": "sine", "amplitude": 0.1, "wavelength": 0, "from": 0, "to": 1},
     r"wavelength: must be in \[0\.001, 100\]"),
    ({"type": "rough", "from": 0, "to": 1, "seed": 1, "class": "I"},
     r"unknown ISO 8608 class 'I'"),
    ({"type": "rough", "from": 0, "to": 1, "seed": 1},
     r"give either class \(ISO 8608: A to H\) or rms"),
    ({"type": "rough", "from": 0, "to": 1, "seed": 1, "rms": 0.01},
     r"correlation_length: missing"),
    ({"type": "rough", "from": 0, "to": 1, "seed": -1, "class": "A"}, r"seed: must be an integer"),
    ({"type": "rough", "from": 0, "to": 1, "seed": 1.5, "class": "A"}, r"seed: must be an integer"),
    ({"type": "step", "height": 0.1, "at": float("nan")}, r"at: must be a finite number"),
]


@pytest.mark.parametrize("feature,msg", BAD_FEATURES)
def test_bad_features_are_one_line_errors(feature, msg):
    with pytest.raises(ConfigError, match=msg):
        terrain_from_dict({"features": [feature]}, "t.yaml")


# ---- the path the model uses --------------------------------------------------------------------

def test_smoothed_path_stays_within_its_bound_and_exact_path_keeps_one_sided_tangents():
    import casadi as ca

    T = Terrain((Step(0.05, 0.0),), smoothing=1e-3)
    smooth = T.wheel_path(R, (-1.0, 1.0))
    exact = T.wheel_path(R, (-1.0, 1.0), exact=True)
    assert 0.5e-3 < smooth.departure.distance <= 1e-3
    assert smooth.departure.x == pytest.approx(-math.sqrt(R**2 - (R - 0.05) ** 2), abs=2e-3)
    s = ca.SX.sym("s")
    f = ca.Function("p", [s], list(exact.at(s)))
    (k,) = exact.kinks
    sk = exact.s_kink[0]
    for side, t_ref in ((-1, k.t_in), (1, k.t_out)):
        O, g, et, n = (np.asarray(v).ravel() for v in f(sk + side * 1e-9))
        assert np.allclose(et, t_ref, atol=1e-6)
        assert np.allclose(O, k.point, atol=1e-8)
    # Away from the kink both paths agree with the exact samples.
    for sv in (sk - 0.2, sk + 0.1):
        i = np.argmin(np.abs(exact.sigma - sv))
        assert np.allclose(np.asarray(f(exact.sigma[i])[0]).ravel(), exact.O[:, i], atol=1e-12)


def test_sampled_bump_profile_reproduces_the_analytic_bump_terms(tmp_path):
    # Every 0.2 mm: the slope of a polyline is off by h·κ/2 within each segment, so the
    # sampling, not the envelope, sets the tolerance.
    xs = np.linspace(-1.3, 1.3, 13001)
    ys = 0.225 * np.exp(-(xs / 0.225) ** 2)
    rows = "".join(f"{a:.17g},{b:.17g}\n" for a, b in zip(xs, ys, strict=True))
    (tmp_path / "b.csv").write_text("x,y\n" + rows)
    (tmp_path / "t.yaml").write_text("name: sampled\nprofile: {file: b.csv}\n"
                                     "route: {start: -0.4, end: 0.4}\n")
    rover = load_rover(ROOT / "configs" / "cedra.yaml")
    exact = RoverModel(rover, load_terrain(ROOT / "configs" / "bump.yaml"))
    sampled = RoverModel(rover, load_terrain(tmp_path / "t.yaml"))
    assert type(sampled.kin.path).__name__ == "EnvelopePath"
    th = exact.theta0
    # The same physical state: the reference wheel's centre at the same point.
    for x in (-0.3, -0.1, 0.05, 0.2):
        ca_ = exact.kin.assemble(x, th)
        P = exact.kin.positions(ca_, th)
        X_ref = P[rover.wheels[rover.ref_index].centre][0]
        cb = sampled.kin.assemble(sampled.kin.path.from_abscissa(X_ref), th)
        Pb = sampled.kin.positions(cb, th)
        for name in P:
            assert np.allclose(P[name], Pb[name], atol=1e-6), name
        ta, tb = exact.evaluate(ca_, th), sampled.evaluate(cb, th)
        weight = 9.81 * float(exact.cg(c=ca_, theta=th)["mass"])
        # u is along the wheel's path in both: the terms agree to the sampling's accuracy.
        # The facets of a linear profile tilt the contact normal by up to h·κ/2 ≈ 1e-3 rad:
        # the terms agree to a few 1e-4 of their size along the route.
        assert tb.W == pytest.approx(ta.W, abs=5e-4 * 8.9)       # |W| reaches 8.9 kg
        assert tb.M == pytest.approx(ta.M, rel=5e-4)
        assert np.allclose(tb.Nx0, ta.Nx0, rtol=0, atol=5e-4 * weight)
        assert np.allclose(tb.E, ta.E, rtol=5e-4, atol=1e-4)


# ---- μ_req against rigid-body statics -----------------------------------------------------------

def _cart_geometry(H: float, wheel: str, after: bool) -> dict:
    """Wheel centres, contacts and normals of the cart with ``wheel`` at the step's edge."""
    p = load_rover(CART).parameters
    L, r = p["L"], p["r"]
    xm = -math.sqrt(r**2 - (r - H) ** 2)
    up = np.array([0.0, 1.0])
    edge_n = np.array([xm, r - H]) / r
    if wheel == "w2":
        W2 = np.array([xm, r])
        W1 = W2 - [L, 0]
        contacts = [(np.array([W1[0], 0.0]), up),
                    (np.array([0.0, H]), edge_n) if after else (np.array([xm, 0.0]), up)]
    else:
        W1 = np.array([xm, r])
        W2 = W1 + [math.sqrt(L**2 - H**2), H]
        contacts = [(np.array([0.0, H]), edge_n) if after else (np.array([xm, 0.0]), up),
                    (np.array([W2[0], H]), up)]
    psi = math.atan2(W2[1] - W1[1], W2[0] - W1[0])
    C = W1 + np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]]) \
        @ [p["a"], p["h"]]
    masses = [(p["m_body"], C), (p["m_wheel"], W1), (p["m_wheel"], W2)]
    return {"contacts": contacts, "masses": masses, "psi": psi}


def _cart_mu(geo: dict) -> tuple[float, float]:
    """μ_req of the cart by force and moment balance of the whole cart (quasi-static): the
    contact forces N_j·n_j + f_j·t_j balance the weight; each wheel's torque is r·f_j."""
    (P1, n1), (P2, n2) = geo["contacts"]
    t1, t2 = np.array([n1[1], -n1[0]]), np.array([n2[1], -n2[0]])
    Wt = sum(m for m, _ in geo["masses"]) * 9.81
    M_w = sum(-m * 9.81 * (X[0] - P1[0]) for m, X in geo["masses"])  # weight's moment at P1
    d = P2 - P1

    def cross(a, b):
        return a[0] * b[1] - a[1] * b[0]

    def solve(f1: float) -> tuple[float, float, float]:
        # Unknowns N1, N2, f2: Fx, Fy and the moment about P1.
        A = np.array([[n1[0], n2[0], t2[0]], [n1[1], n2[1], t2[1]],
                      [0.0, cross(d, n2), cross(d, t2)]])
        rhs = np.array([-f1 * t1[0], Wt - f1 * t1[1], -M_w])
        return tuple(np.linalg.solve(A, rhs))

    def need(f1: float) -> float:
        N1, N2, f2 = solve(f1)
        if N1 < 0 or N2 < 0:
            return math.inf
        return max(abs(f1) / N1 if N1 > 0 else (0 if f1 == 0 else math.inf),
                   abs(f2) / N2 if N2 > 0 else (0 if f2 == 0 else math.inf))

    # Optimal: the least of a quasi-convex function of f1, by a scan and golden sections.
    grid = np.linspace(-2 * Wt, 2 * Wt, 4001)
    vals = [need(f) for f in grid]
    i = int(np.argmin(vals))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    g = (math.sqrt(5) - 1) / 2
    for _ in range(200):
        c1, c2 = b - g * (b - a), a + g * (b - a)
        if need(c1) <= need(c2):
            b = c2
        else:
            a = c1
    optimal = need(0.5 * (a + b))
    # Equal torques: f1 = f2 = f; unknowns N1, N2, f.
    A = np.array([[n1[0], n2[0], t1[0] + t2[0]], [n1[1], n2[1], t1[1] + t2[1]],
                  [0.0, cross(d, n2), cross(d, t2)]])
    N1, N2, f = np.linalg.solve(A, [0.0, Wt, -M_w])
    equal = max(abs(f) / N1, abs(f) / N2) if N1 > 0 and N2 > 0 else math.inf
    return optimal, equal


@pytest.fixture(scope="module")
def cart():
    return load_rover(CART)


@pytest.mark.parametrize("H", [0.03, 0.05, 0.08])
def test_cart_mu_required_on_a_step_matches_its_force_and_moment_balance(cart, H):
    m = RoverModel(cart, Terrain((Step(H, 0.0),)))
    prof = friction_profile(m, step=5e-3)
    found = 0
    for i, kind in enumerate(prof.kind):
        if kind == "sample":
            continue
        wheel, side = kind.split()[0], kind.split()[1]
        geo = _cart_geometry(H, wheel, side == "after")
        opt, eq = _cart_mu(geo)
        assert prof.optimal[i] == pytest.approx(opt, rel=1e-6, abs=1e-8), kind
        assert prof.equal[i] == pytest.approx(eq, rel=1e-6, abs=1e-8), kind
        found += 1
    assert found == 4
    # Flat stretches need no friction at rest; the route maximum is at a kink.
    flat = [i for i, k in enumerate(prof.kind) if k == "sample" and prof.s[i] < -0.6]
    assert flat and np.all(prof.optimal[flat] < 1e-9)
    assert prof.worst("optimal")[0] == pytest.approx(max(
        _cart_mu(_cart_geometry(H, w, True))[0] for w in ("w1", "w2")), rel=1e-6)


def test_cart_climb_height_matches_the_hand_balance(cart):
    mu = 0.6
    res = climb_height(cart, mu=mu, tol=4e-4, upper=0.099, step=5e-3)

    def worst(H: float, k: int) -> float:
        return max(_cart_mu(_cart_geometry(H, w, True))[k] for w in ("w1", "w2"))

    for k, mode in enumerate(("optimal", "equal")):
        lo, hi = 1e-4, 0.099
        for _ in range(16):  # to 1.5e-6 m, far inside the tolerance below
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if worst(mid, k) <= mu else (lo, mid)
        assert res.height_m[mode] == pytest.approx(lo, abs=6e-4), mode
        assert res.height_over_r[mode] == pytest.approx(res.height_m[mode] / R)
        # The bracket reported holds the hand-balance height (to its 1.5e-6 m) and is as
        # narrow as the tolerance asked for.
        crossed, failed = res.bracket[mode]
        assert crossed == res.height_m[mode] and crossed - 2e-6 <= lo <= failed + 2e-6
        assert 0 < failed - crossed <= 4e-4
        d = res.as_dict()[mode]
        assert (d["crossed_m"], d["not_crossed_m"]) == (crossed, failed)
    assert res.height_m["equal"] <= res.height_m["optimal"]


def test_optimal_mu_required_brackets_the_traction_qp(cart):
    """At μ_req + 1e-6 the traction QP (a different solver, slack penalties) finds torques
    that meet every limit; at μ_req − 1e-3 it does not."""
    from rover_opt.rover.traction import TractionController

    rover = load_rover(ROOT / "configs" / "cedra.yaml")
    m = RoverModel(rover, load_terrain(ROOT / "configs" / "bump.yaml"))
    th = m.theta0
    lo, hi = m.kin.route(th)
    xs = np.linspace(lo, hi, 9)[1:-1]
    C = m.kin.march(xs, th)
    solver = FrictionSolver(m)
    checked = 0
    for c in C:
        t = m.evaluate(c, th)
        need = solver.at(t, 0.0)
        if need.optimal < 1e-3:
            continue
        assert TractionController(m, mu=need.optimal + 1e-6).solve(t, 0.0).feasible
        assert not TractionController(m, mu=need.optimal - 1e-3).solve(t, 0.0).feasible
        eq = TractionController(m, mu=need.equal + 1e-9).equal(t, 0.0)
        assert eq.feasible and np.max(np.abs(eq.f) / eq.N) == pytest.approx(need.equal)
        checked += 1
    assert checked >= 4


# ---- studies over a course and for the friction needed ------------------------------------------

def _study(tmp_path, body: str, name: str = "s.yaml") -> Path:
    base = (ROOT / "studies" / "cedra_energy.yaml").read_text()
    design = base[base.index("design:"):base.index("constraints:")]
    text = (f"rover: {ROOT / 'configs' / 'cedra.yaml'}\n" + body + design
            + "constraints:\n  friction: {mu: 0.6}\n  clearance: {min: 0.02}\n"
            + "  transmission: {min_deg: 20}\n  spring_stroke: {min: 0.05, max: 0.30}\n"
            + "  envelope: {length: 1.10, height: 0.60}\n"
            + "nodes: 20\nverify_factor: 10\nsolver: {tol: 1.0e-5, max_iter: 300, backoff: 0.08}\n")
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.slow
def test_robust_study_is_verified_on_every_route(tmp_path):
    from rover_opt.design.study import run_study

    bump = ROOT / "configs" / "bump.yaml"
    p = _study(tmp_path, f"name: robust\nobjective: energy\naggregate: worst\nterrains:\n"
               f"  - {{file: {bump}, weight: 1}}\n"
               f"  - {{file: {bump}, weight: 1, name: loaded, overrides: {{m_body: 26.0}}}}\n")
    res = run_study(p, out=tmp_path / "run", progress=False)
    s = res.summary.to_dict()
    assert res.status == "optimal", s["verification_violations"]
    assert set(s["per_terrain"]) == {"bump", "loaded"}
    for name, v in s["per_terrain"].items():
        assert v["verification_violations"] == [], name
        assert v["optimized"]["min_normal_margin_N"] >= 0
        assert v["optimized"]["max_friction_use"] <= 1 + 1e-9
    # The heavier rover needs more energy with the same linkage; the course reports the worst.
    per = s["per_terrain"]
    assert per["loaded"]["optimized"]["energy_J"] > per["bump"]["optimized"]["energy_J"]
    assert s["optimized"]["energy_J"] == max(v["optimized"]["energy_J"] for v in per.values())
    assert s["optimized"]["energy_J"] < s["initial"]["energy_J"]
    # One design, and it loads back as a rover.
    rover = load_rover(tmp_path / "run" / "design.yaml")
    for k, v in s["design"].items():
        assert rover.parameters[k] == pytest.approx(v)
    assert rover.parameters["m_body"] == 20.0   # the override is the scenario's, not the design's
    for name in ("bump", "loaded"):
        assert (tmp_path / "run" / "terrains" / name / "series_optimized.csv").is_file()


@pytest.mark.slow
def test_friction_objective_with_equal_torques_is_verified(tmp_path):
    from rover_opt.design.study import run_study

    p = _study(tmp_path, f"name: eq\nobjective: friction_required\ntorques: equal\n"
               f"terrain: {ROOT / 'configs' / 'bump.yaml'}\n")
    res = run_study(p, out=tmp_path / "run", progress=False)
    s = res.summary.to_dict()
    assert res.status == "optimal", s["verification_violations"]
    nlp = s["nlp_objectives_at_nodes"]["friction_required"]
    got = s["optimized"]["mu_required_equal"]
    # The fine grid sees the peaks between the 20 nodes (12 cm apart): it needs at least what
    # the nodes needed, and still no more than the rover has, and far less than at the start.
    assert nlp - 0.02 <= got <= 0.6
    assert got < 0.5 * s["initial"]["mu_required_equal"]


COURSE_ERRORS = [
    ("terrain: {b}\nterrains:\n  - {{file: {b}}}\n", r"terrains: give terrain \(one\), terrains"),
    ("aggregate: worst\n", r"aggregate: goes with terrains"),
    ("terrains:\n  - {{file: {b}, overrides: {{l3: 0.5}}}}\n",
     r"terrains\[0\]\.overrides\.l3: l3 is in the design"),
    ("terrains:\n  - {{file: {b}, overrides: {{colour: 1}}}}\n",
     r"terrains\[0\]\.overrides\.colour: 'colour' is neither a parameter"),
    ("terrains:\n  - {{file: {b}}}\n  - {{file: {b}}}\n", r"terrains\[1\]\.name: 'bump' names two"),
    ("terrains:\n  - {{file: {b}, weight: 0}}\n", r"terrains: needs at least one positive weight"),
    ("terrains:\n  - {{file: {b}, overrides: {{mu: -1}}}}\n", r"overrides\.mu: must be > 0"),
    ("terrains:\n  - {{file: {b}, overrides: {{m_body: -5}}}}\n", r"overrides\.m_body"),
    ("terrains:\n  - {{file: {b}}}\naggregate: max\n", r"aggregate: 'max' is not one of"),
    ("terrains: []\n", r"terrains: must list at least one"),
    ("terrains:\n  - {{weight: 1}}\n", r"terrains\[0\]\.file: missing"),
    ("torques: some\n", r"torques: 'some' is not one of the torque modes"),
]


@pytest.mark.parametrize("body,msg", COURSE_ERRORS)
def test_bad_courses_are_one_line_errors(tmp_path, body, msg):
    from rover_opt.design.study import load_study

    b = ROOT / "configs" / "bump.yaml"
    p = _study(tmp_path, "name: bad\nobjective: energy\n" + body.format(b=b))
    with pytest.raises(ConfigError, match=msg):
        load_study(p)


def test_free_wheel_radius_on_a_step_is_refused(tmp_path):
    from rover_opt.design.study import load_study

    p = _study(tmp_path, f"name: r\nobjective: energy\nterrain: {ROOT / 'configs' / 'step.yaml'}\n")
    p.write_text(p.read_text().replace("design:\n", "design:\n  r: {lower: 0.08, upper: 0.12}\n"))
    with pytest.raises(ConfigError, match=r"design\.r: the wheel radius cannot be free \(or"):
        load_study(p)


# ---- the commands --------------------------------------------------------------------------

def test_traverse_and_climb_commands(tmp_path, capsys):
    import json

    from rover_opt.cli import main

    step = tmp_path / "s.yaml"
    step.write_text("name: s\nfeatures:\n  - {type: step, height: 0.02, at: 0.0}\n")
    assert main(["traverse", str(CART), "--terrain", str(step), "--json", "--step", "0.005",
                 "--out", str(tmp_path / "t")]) == 0
    d = json.loads(capsys.readouterr().out)
    for mode in ("optimal", "equal"):
        assert set(d["mu_required"][mode]) >= {"max", "at"}
    assert d["mu_required"]["optimal"]["max"] <= d["mu_required"]["equal"]["max"]
    assert d["path"]["kind"] == "envelope" and d["path"]["kinks"] == 1
    for f in ("mu_required.csv", "mu_required.png", "summary.json"):
        assert (tmp_path / "t" / f).is_file()
    # Nothing computed is replaced without --force.
    assert main(["traverse", str(CART), "--terrain", str(step), "--out",
                 str(tmp_path / "t")]) == 2
    assert "exists" in capsys.readouterr().err
    # A step the cart cannot cross with its μ = 0.6: exit 1, and why.
    high = tmp_path / "h.yaml"
    high.write_text("name: h\nfeatures:\n  - {type: step, height: 0.05, at: 0.0}\n")
    assert main(["traverse", str(CART), "--terrain", str(high), "--step", "0.005"]) == 1
    assert "cannot cross with μ = 0.6: it needs 0.92" in capsys.readouterr().err
    assert main(["climb", str(CART), "--json", "--tol", "0.002", "--upper", "0.099"]) == 0
    c = json.loads(capsys.readouterr().out)
    for mode in ("optimal", "equal"):
        assert c[mode]["height_over_r"] == pytest.approx(c[mode]["height_m"] / R)
    assert 0 < c["equal"]["height_m"] <= c["optimal"]["height_m"] < 0.099


@pytest.mark.parametrize("argv,msg", [
    (["climb", str(CART), "--mu", "0"], r"argument --mu: must be in \(0, 10\]"),
    (["climb", str(CART), "--mu", "nan"], r"argument --mu: must be a finite number"),
    (["climb", str(CART), "--upper", "-1"], r"argument --upper: must be in \(0, 10\]"),
    (["traverse", str(CART), "--speed", "-1"], r"argument --speed: must be in \[0, 100\]"),
    (["traverse", str(CART), "--step", "0"], r"argument --step: must be in \[1e-05, 1\]"),
])
def test_bad_flags_of_the_course_commands(argv, msg, capsys):
    from rover_opt.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and __import__("re").search(msg, err), err


def test_hostile_ground_is_refused_or_bounded(tmp_path):
    # Rough ground needs waves shorter than its stretch.
    with pytest.raises(ConfigError, match=r"features\[0\]\.min_wavelength: must be below half"):
        terrain_from_dict({"features": [{"type": "rough", "from": 0, "to": 1, "class": "D",
                                         "seed": 1, "min_wavelength": 2}]}, "t.yaml")
    with pytest.raises(ConfigError, match=r"features\[0\]\.type: missing; allowed: bump"):
        terrain_from_dict({"features": [{"height": 0.1}]}, "t.yaml")
    # A sine finer than r/20 is refused when the wheel's path is built (it sagged 1 µm under
    # the wheel and took minutes).
    T = terrain_from_dict({"features": [{"type": "sine", "amplitude": 0.001,
                                         "wavelength": 0.001, "from": 0, "to": 0.1}]}, "t.yaml")
    with pytest.raises(ConfigError, match=r"t\.yaml: features\[0\]\.wavelength: 0\.001 m is "
                       r"finer than a wheel of radius 0\.1 m can resolve.*at least r/20"):
        T.wheel_path(R, (-0.3, 0.8))
    # The finest allowed, r/20: 4,000 vertices under one wheel; memory stays bounded by chunks
    # (a finer one took 10 GB at once before).
    T = terrain_from_dict({"features": [{"type": "sine", "amplitude": 0.001,
                                         "wavelength": R / 20, "from": 0, "to": 0.5}]}, "t.yaml")
    import time
    t0 = time.perf_counter()
    path = T.wheel_path(R, (-0.3, 1.2))
    assert time.perf_counter() - t0 < 20
    assert path.O[1].max() == pytest.approx(R + 0.001, abs=2e-5)  # rides on the crests


def test_check_knows_a_profile_only_terrain(tmp_path, capsys):
    from rover_opt.cli import main

    (tmp_path / "g.csv").write_text("0,0\n1,0.01\n2,0\n")
    (tmp_path / "p.yaml").write_text("name: p\nprofile: {file: g.csv}\n")
    assert main(["check", str(tmp_path / "p.yaml"), "--rover", str(CART)]) == 0
    assert "ok: terrain p" in capsys.readouterr().out


@pytest.mark.slow
def test_energy_against_friction_needed_front(tmp_path):
    from rover_opt.design.sweep import run_pareto

    # The two ends are the front's extremes: what the assertions compare.
    res = run_pareto(ROOT / "studies" / "cedra_energy.yaml", ("energy", "friction_required"),
                     2, out=tmp_path / "front", quick=True, progress=False)
    f = res.front.sort_values("nlp_b")
    assert (f["status"] == "optimal").all()
    # Less friction needed costs energy: the verified metrics move against each other.
    assert f["mu_required_optimal"].iloc[0] < f["mu_required_optimal"].iloc[-1]
    assert f["energy_J"].iloc[0] > f["energy_J"].iloc[-1]
    # Where μ is minimized (the min-b end) the NLP's μ at the nodes is what the fine re-run
    # needs, to the node spacing; elsewhere it is only a bound (ε, or the rover's μ).
    end = f[f["kind"] == "min_b"].iloc[0]
    assert end["nlp_b"] == pytest.approx(end["mu_required_optimal"], rel=0.1)
    assert (f["nlp_b"] >= f["mu_required_optimal"] - 0.02).all()


def test_climb_says_once_that_kink_states_could_not_be_placed(cart, monkeypatch, caplog):
    """Every height tried whose crossing skips a one-sided kink state warns; the climb
    gathers them into one warning that counts them."""
    import logging

    from rover_opt.analysis import climb as climb_mod

    log = logging.getLogger("rover_opt")

    def fake(rover, h, speed, step, th, notes=None, why=None, doubts=None):
        log.warning("μ_req: 1 one-sided kink state(s) could not be placed (w2 after kink 1); "
                    "the route maximum there is that of the nearest samples")
        log.warning("something else")
        return (h / 0.05, 2 * h / 0.05)  # crossed up to 0.03 m (optimal), 0.015 m (equal)

    monkeypatch.setattr(climb_mod, "step_need", fake)
    monkeypatch.setattr(log, "propagate", True)
    with caplog.at_level(logging.WARNING, logger="rover_opt"):
        res = climb_height(cart, mu=0.6, tol=1e-3, upper=0.099)
    # Each record once (caplog may hold one twice: at the root and at the logger it watches).
    msgs = [r.getMessage() for r in {id(r): r for r in caplog.records}.values()]
    placed = [m for m in msgs if "could not be placed" in m]
    n = len(res.evaluations)
    assert len(placed) == 1 and placed[0].endswith(f"(at {n} of the step heights tried)")
    assert msgs.count("something else") == n  # other warnings pass as they are
    assert res.height_m["optimal"] == pytest.approx(0.03, abs=1e-3)
    assert not log.filters


def test_climb_warns_where_a_skipped_kink_state_may_need_more_than_mu(cart, monkeypatch,
                                                                      caplog):
    """A height counted crossed whose skipped kink state's bound passes μ is named: the
    height may be lower."""
    import logging

    from rover_opt.analysis import climb as climb_mod

    def fake(rover, h, speed, step, th, notes=None, why=None, doubts=None):
        if 0.02 < h < 0.03:  # crossed (μ_req < 0.6), but the skipped state may need 0.7
            doubts[h] = {"optimal": 0.7, "equal": 0.1}
        return (h / 0.05, 2 * h / 0.05)

    monkeypatch.setattr(climb_mod, "step_need", fake)
    monkeypatch.setattr(logging.getLogger("rover_opt"), "propagate", True)
    with caplog.at_level(logging.WARNING, logger="rover_opt"):
        res = climb_height(cart, mu=0.6, tol=1e-3, upper=0.099)
    assert res.doubts["optimal"] and all(0.02 < h < 0.03 for h in res.doubts["optimal"])
    assert res.doubts["equal"] == []  # none of its doubtful heights passes μ
    assert any("the height may be lower" in r.getMessage() for r in caplog.records)
    assert res.as_dict()["optimal"]["kink_doubts_at_m"] == res.doubts["optimal"]
