"""Inputs within the documented limits that a hidden-input trial found slow, silently accepted
or failing inside (issue 26, items 4 and 6): each is now a one-line refusal naming the file and
the key, or the right answer, within seconds."""

from __future__ import annotations

import math
import os
import re
import signal
import threading
import time

import numpy as np
import pytest
import yaml

import rover_opt.ground.path as path_module
from rover_opt.cli import main
from rover_opt.core.errors import ConfigError
from rover_opt.core.util import sigint_flag
from rover_opt.ground.features import Sine
from rover_opt.ground.terrain import Terrain
from rover_opt.ground.terrain_file import terrain_from_dict
from rover_opt.rover.rover_file import load_rover
from tests.common import CEDRA, ROOT

R = 0.10  # the CEDRA wheel radius, m
# CEDRA's weight, counted from its file: body 20 kg, fork 3 kg, 6 physical wheels of 1.5 kg.
CEDRA_WEIGHT = (20.0 + 3.0 + 6 * 1.5) * 9.81  # N, on 4 planar wheels


def _write(tmp_path, name: str, data) -> str:
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return str(p)


def _cedra(**edit) -> dict:
    d = yaml.safe_load(CEDRA.read_text())
    for k, v in edit.items():
        d[k] = v
    return d


def _refused(capsys, argv, where: str, pattern: str, seconds: float) -> str:
    """``main(argv)`` exits 2 within ``seconds`` with one line starting ``where: `` that
    matches ``pattern``."""
    t0 = time.perf_counter()
    code = main(argv)
    took = time.perf_counter() - t0
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, (code, err)
    assert lines[0].startswith(f"rover-opt: error: {where}: "), err
    assert re.search(pattern, lines[0]), err
    assert took < seconds, (took, err)
    return lines[0]


# ---- the B-spline fit of the wheel-centre path: bounded, refused early, interruptible -------

@pytest.mark.parametrize("smoothing", [1e-6, 1e-5])
def test_a_smoothing_too_fine_for_the_route_is_refused_at_once(tmp_path, capsys, smoothing):
    # Was: 1e-6 still running at 900 s (10.7 million samples), 1e-5 over 200 s.
    t = _write(tmp_path, "step.yaml", {"name": "s", "smoothing": smoothing,
                                       "features": [{"type": "step", "height": 0.1, "at": 0.0}]})
    line = _refused(capsys, ["check", t], t, r"smoothing: .* needs \d+ spline samples along the "
                    r".* m wheel-centre path; at most 200000: give smoothing >= ", 15)
    # The sharpest kink (the step's 90° corner, |Δê| = √2) is blurred over w = s/(0.399·√2)
    # (the 4·s cap does not bind), independently of the code: the message says so.
    w = smoothing / (math.sqrt(2) / math.sqrt(2 * math.pi))
    shown = float(re.search(r"over ([\d.e+-]+) mm", line).group(1)) * 1e-3
    assert shown == pytest.approx(w, rel=2e-3)


def test_the_least_smoothing_the_refusal_offers_is_accepted(monkeypatch):
    # A smaller sample cap keeps this cheap; the rule is the same at 200,000.
    monkeypatch.setattr(path_module, "MAX_SAMPLES", 20_000)
    T = terrain_from_dict({"smoothing": 2e-4, "features": [{"type": "step", "height": 0.1,
                                                             "at": 0.0}]}, "t.yaml")
    with pytest.raises(ConfigError, match=r"t\.yaml: smoothing: .*at most 20000: give "
                       r"smoothing >= ([\d.e+-]+) m") as e:
        T.wheel_path(R, (-1.0, 1.0))
    lowest = float(re.search(r">= ([\d.e+-]+) m", str(e.value)).group(1))
    assert 2e-4 < lowest < 2e-3
    ok = terrain_from_dict({"smoothing": lowest, "features": [{"type": "step", "height": 0.1,
                                                                "at": 0.0}]}, "t.yaml")
    p = ok.wheel_path(R, (-1.0, 1.0))
    assert len(p.sigma) <= 20_000
    # The blur is resolved: the departure from the exact path, measured on the samples, is the
    # smoothing asked (0.399·|Δê|·w at the kink; the nearest sample is within w/7 of it).
    assert 0.85 * lowest < p.departure.distance <= 1.001 * lowest


def test_a_sine_finer_than_the_wheel_can_feel_is_refused_at_once(tmp_path, capsys):
    # Was: 10 minutes inside the fit for a 1 mm comb over 0.5 m.
    t = _write(tmp_path, "comb.yaml", {"name": "comb", "features": [
        {"type": "sine", "amplitude": 0.01, "wavelength": 0.001, "from": 0.0, "to": 0.5}]})
    line = _refused(capsys, ["check", t], t, r"features\[0\]\.wavelength: 0\.001 m is finer than "
                    r"a wheel of radius 0\.1 m can resolve .* at least r/20 = 0\.005 m", 15)
    # The sag under the wheel it names is λ²/(8r).
    assert "1.2e-06 m" in line


def test_a_needle_answers_in_seconds_and_the_wheel_rides_over_its_tip():
    # Was: inspect over 2 minutes (height 0.225 m, width 1e-5 m).
    T = terrain_from_dict({"features": [{"type": "bump", "height": 0.225, "width": 1e-5}]},
                          "n.yaml")
    t0 = time.perf_counter()
    p = T.wheel_path(R, (-2.0, 2.0))
    assert time.perf_counter() - t0 < 12
    assert len(p.sigma) <= path_module.MAX_SAMPLES
    # The exact envelope over a needle: the circle of radius r about its tip.
    i = int(np.argmax(p.O[1]))
    s = np.linspace(p.sigma[i - 1], p.sigma[i + 1], 2001) - p.sigma[0]
    assert p.envelope.at(s)["O"][1].max() == pytest.approx(0.225 + R, abs=1e-9)


def test_ctrl_c_during_the_spline_fit_stops_at_once(monkeypatch):
    # CasADi catches the KeyboardInterrupt of a Ctrl-C during its B-spline fit (check ran on
    # and said ok at 663 s); fitted in a worker thread, the Ctrl-C reaches the main thread.
    real = path_module.ca.interpolant
    fits, sent = [], []

    def kill() -> None:
        sent.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)

    def slow_fit(*args, **kw):
        fits.append(time.perf_counter())
        # A real SIGINT to this process while CasADi fits 150,000 samples (2-4 s).
        threading.Timer(0.3, kill).start()
        x = np.linspace(0.0, 1.0, 150_000)
        real("slow", "bspline", [x.tolist()], np.sin(x).tolist())
        fits.append(time.perf_counter())
        return real(*args, **kw)

    monkeypatch.setattr(path_module.ca, "interpolant", slow_fit)
    T = Terrain(features=(Sine(0.01, 0.3, 0.0, 0.6),))
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt), sigint_flag():
            T.wheel_path(R, (-0.5, 1.0))
        stopped = time.perf_counter()
    finally:
        signal.signal(signal.SIGINT, old)
    assert len(sent) == 1 and stopped - sent[0] < 0.5
    assert len(fits) == 1  # the slow fit had not finished: the interruption did not wait for it


# ---- refusals that came late --------------------------------------------------------------

def test_a_route_too_long_is_refused_before_the_path_is_built(tmp_path, capsys):
    # Was: 32 s for a 150 m route (the whole path built first).
    t = _write(tmp_path, "long.yaml", {"name": "long", "features": [
        {"type": "bump", "height": 0.05, "width": 0.1}, {"type": "step", "height": 0.05,
                                                          "at": 150.0}]})
    _refused(capsys, ["check", t], t, r"features: the route of the reference wheel .* is "
             r"151\.\d m long; at most 100 m", 8)


def test_a_route_too_long_along_its_path_is_refused_before_the_fit(tmp_path, capsys, monkeypatch):
    # Rough ground of rms 10 m: 8 m of abscissas, over 100 m along the wheel-centre path. Was:
    # refused after 37-79 s (the whole path built, its spline fitted, first).
    fits = []
    monkeypatch.setattr(path_module.ca, "interpolant", lambda *a, **k: fits.append(a))
    t = _write(tmp_path, "rms.yaml", {"name": "rms", "features": [
        {"type": "rough", "from": 0.0, "to": 8.0, "rms": 10, "correlation_length": 1.0,
         "seed": 1}]})
    _refused(capsys, ["check", t], t, r"features: the route of the reference wheel .* is "
             r"1\d\d\.\d m long; at most 100 m", 25)
    assert fits == []


def test_validate_mujoco_refuses_an_out_it_cannot_make_before_the_drive(tmp_path, capsys):
    pytest.importorskip("mujoco")
    (tmp_path / "file").write_text("")
    _refused(capsys, ["validate-mujoco", str(CEDRA), "--out", str(tmp_path / "file" / "run"),
                      "--quiet"], "--out", r"is not a folder", 8)
    if os.geteuid() != 0:  # root writes into a read-only folder
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o555)
        _refused(capsys, ["validate-mujoco", str(CEDRA), "--out", str(ro / "run"), "--quiet"],
                 "--out", r"is not writable", 8)
    assert sorted(p.name for p in tmp_path.iterdir()) in (["file"], ["file", "ro"])


# ---- silently accepted --------------------------------------------------------------------

def _course(tmp_path, override: dict, free_l9: bool) -> str:
    d = {"name": "c", "rover": str(CEDRA),
         "terrains": [{"file": str(ROOT / "configs" / "bump.yaml")},
                      {"file": str(ROOT / "configs" / "bump.yaml"), "name": "other",
                       "overrides": override}],
         "objective": "energy", "nodes": 20,
         "design": {"l1": {"lower": 0.1, "upper": 0.2}}}
    if free_l9:
        d["design"]["l9"] = {"lower": 0.12, "upper": 0.24}
    return _write(tmp_path, "course.yaml", d)


def test_a_course_override_that_breaks_the_linkage_is_named(tmp_path, capsys):
    # Was: check said ok (only the first scenario was assembled), study blamed the rover file.
    s = _course(tmp_path, {"l9": 2.0}, free_l9=False)
    _refused(capsys, ["check", s], s, r"linkage cannot be assembled .*four_bar.* scenario "
             r"'other' with terrains\[1\]\.overrides", 20)


@pytest.mark.parametrize("where", ["rover", "override", "study"])
def test_a_least_normal_force_beyond_the_weight_share_is_refused(tmp_path, capsys, where):
    # Was: N_min 1000 N per wheel against about 320 N of weight passed check.
    share = CEDRA_WEIGHT / 4
    if where == "rover":
        bad = _write(tmp_path, "r.yaml", _cedra(ground={"mu": 0.6, "N_min": 1000}))
        key = "ground.N_min"
    elif where == "override":
        bad, key = _course(tmp_path, {"N_min": 1000}, False), r"terrains\[1\]\.overrides\.N_min"
    else:
        d = yaml.safe_load(open(_course(tmp_path, {"mu": 0.5}, False)).read())
        d["constraints"] = {"normal_force": {"min": 1000}}
        bad, key = _write(tmp_path, "s.yaml", d), r"constraints\.normal_force\.min"
    line = _refused(capsys, ["check", bad], bad, key + r": 1000 N on each of the 4 wheels is "
                    r"more than the rover's weight 313\.9 N \(32 kg\)", 20)
    assert f"at most {share:.4g} N" in line


def test_the_weight_share_itself_is_a_floor_a_rover_can_meet(tmp_path):
    share = CEDRA_WEIGHT / 4
    assert load_rover(_write(tmp_path, "a.yaml", _cedra(
        ground={"mu": 0.6, "N_min": 0.999 * share}))).ground.N_min == pytest.approx(
        0.999 * share)
    with pytest.raises(ConfigError, match=r"ground\.N_min: .*at most 78\.48 N"):
        load_rover(_write(tmp_path, "b.yaml", _cedra(ground={"mu": 0.6,
                                                             "N_min": 1.001 * share})))


def _spring_on_one_point() -> dict:
    d = _cedra()
    d["points"]["S_c"] = list(d["points"]["S_b"])  # the same place on the same body
    d["springs"][0]["to"] = "S_c"
    return d


@pytest.mark.parametrize("command", ["check", "inspect"])
def test_a_spring_whose_ends_are_one_point_is_refused(tmp_path, capsys, command):
    # Was: an internal error (exit 4, a QP failure) in inspect and traverse; check said ok.
    bad = _write(tmp_path, "sp.yaml", _spring_on_one_point())
    argv = ["check", bad] if command == "check" else ["inspect", bad, "--x2", "-1.5"]
    _refused(capsys, argv, bad, r"springs\[0\]: the ends S_b and S_c of spring front are one "
             r"point", 20)


TABLE = [  # already refused: kept so
    ("no_load_speed", lambda d: d["motors"].update(no_load_speed=1),
     r"motors\.no_load_speed: must be above the wheels' rate at drive\.speed"),
    ("three_d_list", lambda d: d.update(three_d=[]), r"three_d: must be a mapping, got list"),
]


@pytest.mark.parametrize("name,edit,pattern", TABLE, ids=[t[0] for t in TABLE])
def test_rover_values_that_passed_check_are_refused(tmp_path, name, edit, pattern):
    d = _cedra()
    edit(d)
    with pytest.raises(ConfigError, match=pattern):
        load_rover(_write(tmp_path, f"{name}.yaml", d))


def test_a_mistyped_first_profile_row_is_not_a_header(tmp_path, capsys):
    (tmp_path / "g.csv").write_text("0.0,0.O\n1.0,0.0\n2.0,0.1\n")
    t = _write(tmp_path, "p.yaml", "name: p\nprofile: {file: g.csv}\n")
    _refused(capsys, ["check", t], str(tmp_path / "g.csv"), r"row 1: not numbers: '0\.0,0\.O'", 8)


# ---- false kinks ---------------------------------------------------------------------------

def _washboard(radius_min: float) -> Terrain:
    """Ten waves of 0.3 m whose smallest concave radius λ²/(4π²A) is ``radius_min``, m."""
    lam = 0.3
    return Terrain(features=(Sine(lam**2 / (4 * math.pi**2 * radius_min), lam, 0.0, 3.0),))


def test_a_followable_washboard_has_no_kinks_but_its_start():
    # Was: 410 hinges of 0.01 rad, one per polyline vertex (200 per wavelength).
    T = _washboard(0.114)
    p = T.wheel_path(R, (-1.0, 4.0))
    # One corner: the slope break where the sine starts. It rises at atan(2πA/λ) = 0.397 rad
    # there and less further on, where the wheel touches it: the kink turns a little less.
    assert len(p.kinks) == 1 and abs(p.kinks[0].point[0]) < R
    assert 0.3 < p.kinks[0].angle < math.atan(2 * math.pi * T.features[0].amplitude / 0.3)
    # The path then is the offset of the smooth sine: O = (x, y) + r·n̂, independently.
    sine = T.features[0]
    x = np.linspace(0.5, 2.5, 41)
    k = 2 * math.pi / sine.wavelength
    y, dy = sine.amplitude * np.sin(k * x), sine.amplitude * k * np.cos(k * x)
    n = np.stack([-dy, np.ones_like(x)]) / np.sqrt(1 + dy**2)
    O = np.stack([x, y]) + R * n
    ca = path_module.ca
    sym = ca.MX.sym("s")
    centre = ca.Function("O", [sym], [p.at(sym)[0]])  # the smoothed path the dynamics use
    for j in range(len(x)):
        got = np.asarray(centre(p.from_abscissa(O[0, j]))).ravel()
        # Within the polyline's chord sag h²κ/8 = (λ/200)²·(1/0.114 m)/8 = 2.5 µm.
        assert got[1] == pytest.approx(O[1, j], abs=4e-6)


def test_a_washboard_the_wheel_cannot_follow_keeps_its_kinks():
    # Concave radius 0.05 m < r: the wheel bridges every trough (two contacts), a real kink.
    p = _washboard(0.05).wheel_path(R, (-1.0, 4.0))
    troughs = sum(1 for k in p.kinks if 0.2 < k.point[0] < 2.9)
    assert troughs >= 9


def test_a_ramp_corner_stays_a_kink():
    # A break of the ground is a corner whatever its local radius.
    T = terrain_from_dict({"features": [{"type": "ramp", "from": 0.0, "to": 1.0,
                                         "height": 0.1}]}, "r.yaml")
    p = T.wheel_path(R, (-1.0, 2.0))
    assert len(p.kinks) == 1 and p.kinks[0].angle == pytest.approx(math.atan(0.1), rel=1e-6)


# ---- item 4 --------------------------------------------------------------------------------

def test_same_track_wheels_that_overlap_at_rest_are_refused(tmp_path, capsys):
    d = yaml.safe_load((ROOT / "configs" / "rocker_bogie.yaml").read_text())
    d["parameters"].update(l3=0.05, l4=0.05, r=0.08)
    bad = _write(tmp_path, "rb.yaml", d)
    _refused(capsys, ["check", bad], bad, r"checks\.same_track\[0\]: wheels w1 and w2 share a "
             r"track and overlap at rest: their centres are 0\.1 m apart, less than two radii "
             r"\(0\.16 m\)", 15)


def test_a_rover_file_given_to_study_says_what_a_study_is(tmp_path, capsys):
    _refused(capsys, ["study", str(CEDRA), "--out", str(tmp_path / "run")], str(CEDRA),
             r"<top>: this is a rover description, not a study", 8)
    assert not (tmp_path / "run").exists()
