"""Bad input files are one-line errors naming the file, the dotted key and what is allowed.

One table row per case reported by the tester (tracebacks, hangs, silently accepted files),
plus the checks that replace them: physical positivity, limits, integers, duplicate keys,
grid-independent followability and the ``check`` command.
"""

import copy
import math
import os
import re
import time

import numpy as np
import pytest
import yaml

from rover_opt import load_rover, load_terrain
from rover_opt.cli import main
from rover_opt.core.errors import AssemblyError, ConfigError
from rover_opt.core.expr import ExprError, names_in, value
from rover_opt.design.study import check_rover, check_study, load_study
from rover_opt.ground.terrain import Bump, Terrain, check_route
from tests.common import BUMP, CEDRA, ROOT

ENERGY = ROOT / "studies" / "cedra_energy.yaml"
CEDRA_D = yaml.safe_load(CEDRA.read_text())
ENERGY_D = yaml.safe_load(ENERGY.read_text())


def _rover(tmp_path, change):
    d = copy.deepcopy(CEDRA_D)
    change(d)
    p = tmp_path / "rover.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def _offset(e):
    return lambda d: d["points"].update(P_m=["W1", "psi", [e, 0]])


def _unlist(name, **params):
    def change(d):
        d["positive"].remove(name)
        d["parameters"].update(params)
    return change


OFFSET = r"rover\.yaml: points\.P_m\[2\]\[0\]: "
ALLOWED = r"; allowed: numbers, parameter names, pi, \+ - \* / \*\* and unary \+ -"
BAD_ROVERS = [
    (_offset("1/0"), OFFSET + r"'1/0' divides by zero at the parameter values"),
    (_offset("10**10**10"), OFFSET + r"'10\*\*10\*\*10' overflows"),
    (_offset("l2 % 1"), OFFSET + r"'l2 % 1' uses '%'" + ALLOWED),
    (_offset("l2 if l1 else l3"), OFFSET + r"'.*' uses if/else" + ALLOWED),
    (_offset("l2 < l1"), OFFSET + r"'.*' uses a comparison" + ALLOWED),
    (_offset("'l2'"), OFFSET + r"\"'l2'\" uses a quoted string \(write the name without quotes\)"),
    (_offset("abs(l2)"), OFFSET + r"'.*' uses a function call"),
    (_offset("l2^2"), OFFSET + r"'.*' uses '\^' \(write powers as \*\*\)"),
    (_offset("(-1)**0.5"), OFFSET + r"'.*' has no real value"),
    (_offset("1e308*10"), OFFSET + r"'.*' is not finite"),
    (_offset("l2 +"), OFFSET + r"'l2 \+' is not a valid expression"),
    (_offset("l2" + " + l2" * 60), OFFSET + r"expression of 302 characters; at most 200"),
    (lambda d: d["springs"][0].update(stiffness="-k"),
     r"rover\.yaml: springs\[0\]\.stiffness: must be > 0 \(a spring stiffness, N/m\); '-k' = -500"),
    (lambda d: d["springs"][0].update(stiffness="k - 600"),
     r"springs\[0\]\.stiffness: must be > 0 \(a spring stiffness, N/m\); 'k - 600' = -100"),
    (lambda d: d["springs"][0].update(free_length=0),
     r"springs\[0\]\.free_length: must be > 0 \(a spring free length, m\), got 0"),
    (lambda d: d["bodies"]["body"].update(mass=-20),
     r"rover\.yaml: bodies\.body\.mass: must be > 0 \(a mass, kg\), got -20"),
    (lambda d: d["bodies"]["fork"].update(inertia="-I_fork"),
     r"bodies\.fork\.inertia: must be > 0 \(an inertia, kg·m²\)"),
    (lambda d: d["wheel"].update(mass=-1.5), r"wheel\.mass: must be > 0 \(a mass, kg\), got -1\.5"),
    (lambda d: d["wheel"].update(inertia=0), r"wheel\.inertia: must be > 0 \(an inertia"),
    # Not listed under positive: physical positivity does not depend on that list.
    (_unlist("m_body", m_body=-20),
     r"parameters\.m_body: must be > 0 \(a mass, kg, used as bodies\.body\.mass\), got -20"),
    (_unlist("k", k=-500), r"parameters\.k: must be > 0 \(a spring stiffness, N/m, used as "
     r"springs\[0\]\.stiffness\)"),
    (_unlist("r", r=-0.1), r"parameters\.r: must be in \[0\.001, 10\] m \(the wheel radius\)"),
    (lambda d: d["parameters"].update(r=1e12),
     r"parameters\.r: must be in \[0\.001, 10\] m \(the wheel radius\), got 1e\+12"),
    (lambda d: d["parameters"].update(r=1e-300),
     r"parameters\.r: must be in \[0\.001, 10\] m \(the wheel radius\), got 1e-300"),
    # 1e300 used to overflow to NaN in the traction QP (a CasADi RuntimeError traceback).
    (lambda d: d["parameters"].update(l12=1e300),
     r"parameters\.l12: must be in \[-1e\+06, 1e\+06\], got 1e\+300"),
    (lambda d: d["points"].update(C_body=["W1", "psi", ["L1", 1e300]]),
     r"points\.C_body\[2\]\[1\]: must be in \[-1e\+06, 1e\+06\]"),
    (_offset("l2*1e300"), OFFSET + r"must be in \[-1e\+06, 1e\+06\]; 'l2\*1e300' = 3\.5e\+299"),
    (lambda d: d["motors"].update(loss_coefficient=1e300),
     r"motors\.loss_coefficient: must be > 0 and <= 1e\+06, got 1e\+300"),
    (lambda d: d["wheels"][2].update(x_guess=1e6),
     r"wheels\[2\]\.x_guess: must be in \[-20, 20\] m, got 1e\+06"),
    (lambda d: d.update(positive="l1"), r"positive: must be a list of parameter names"),
    (lambda d: d.update(positive=["l1", "l99"]), r"positive\[1\]: 'l99' is not one of parameters"),
    (lambda d: d["drive"].update(top_speed=0.1),
     r"drive\.top_speed: must be >= drive\.speed \(0\.2 m/s\), got 0\.1"),
    (lambda d: d["drive"].update(speed=1000, top_speed=2000),
     r"drive\.speed: must be in \[0\.001, 100\] m/s, got 1000"),
    (lambda d: d["wheels"][1].update(count=1.5),
     r"wheels\[1\]\.count: must be an integer, got 1\.5"),
    (lambda d: d["wheels"][1].update(count=True), r"wheels\[1\]\.count: must be a number"),
    (lambda d: d["parameters"].update(l1=True), r"parameters\.l1: must be a number, got True"),
    (lambda d: d["parameters"].update(pi=3.0), r"parameters\.pi: 'pi' is not a usable parameter"),
    (lambda d: d["wheel"].update(radius=["r"]), r"wheel\.radius: must name a parameter"),
    (lambda d: d["wheels"][0].update(carrier=["psi"]), r"wheels\[0\]\.carrier: \['psi'\] is not"),
    (lambda d: d["bodies"]["body"].update(angle={"a": 1}), r"bodies\.body\.angle: "),
    (lambda d: d["loops"].update(four_bar=[["B"], "B"]), r"loops\.four_bar: unknown point"),
    (lambda d: d.update(springs=5), r"springs: must be a list, got int"),
    (lambda d: d.update(name="../elsewhere"), r"rover\.yaml: name: must be 1 to 100 printable"),
]


@pytest.mark.parametrize("change,msg", BAD_ROVERS)
def test_bad_rover_is_refused_at_load(tmp_path, change, msg):
    p = _rover(tmp_path, change)
    with pytest.raises(ConfigError) as e:
        load_rover(p)
    assert re.search(msg, str(e.value)), str(e.value)


def test_negative_body_mass_is_an_exit_2_not_negative_normal_forces(tmp_path, capsys):
    p = _rover(tmp_path, lambda d: d["bodies"]["body"].update(mass=-20))
    assert main(["inspect", str(p), "--x2", "0.0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{p}: bodies.body.mass: must be > 0 (a mass, kg)" in err


def test_inspect_of_a_negative_stiffness_expression_is_a_one_line_error(tmp_path, capsys):
    p = _rover(tmp_path, lambda d: d["springs"][0].update(stiffness="-k"))
    assert main(["inspect", str(p), "--x2", "0.0"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "springs[0].stiffness: must be > 0" in err


def test_equivalent_expressions_and_exponent_floats_are_accepted(tmp_path):
    def change(d):
        d["points"]["P_m"] = ["W1", "psi", ["l2*1", "0*l1"]]
        d["points"]["W2"] = ["P_m", "theta_b", ["-(l1)", "+-l15"]]
        d["bodies"]["body"]["mass"] = "m_body / 2 + m_body / 2"
    p = _rover(tmp_path, change)
    ref = load_rover(CEDRA)
    assert load_rover(p).parameters == ref.parameters
    # YAML 1.1 reads 1e-6 as a string; here it is a number, as the limit messages print it.
    t = tmp_path / "t.yaml"
    t.write_text("features:\n  - {type: bump, height: 2.25e-1, width: 225e-3, centre: 0}\n")
    assert load_terrain(t).features == load_terrain(BUMP).features


def test_expressions_are_checked_and_evaluated_numerically():
    env = {"a": 2.0, "b": 0.0}
    assert value("a**2 - -a + pi", env) == pytest.approx(4 + 2 + math.pi)
    assert names_in("a*b + pi") == {"a", "b", "pi"}
    for bad, msg in [("a/b", "divides by zero"), ("b**-1", "divides by zero"),
                     ("10**10**10", "overflows"), ("c", "unknown parameter 'c'"),
                     ("a if b else a", "if/else"), ("a.real", "attribute"),
                     ("[a]", "a list"), ("a and b", "and/or"), ("lambda: a", "lambda"),
                     ("__import__('os')", "function call"), ("a @ b", "'@'"),
                     ("a // b", "'//'"), ("not a", "'not'"), ("-" * 150 + "a", None)]:
        if msg is None:  # deep but short: valid
            assert value(bad, env) == 2.0
            continue
        with pytest.raises(ExprError, match=re.escape(msg)):
            value(bad, env)


def _text(tmp_path, name, data: bytes):
    p = tmp_path / name
    p.write_bytes(data)
    return p


def test_duplicate_keys_are_refused_with_key_and_line(tmp_path, capsys):
    text = CEDRA.read_text()
    lines = text.splitlines(keepends=True)
    i = next(k for k, ln in enumerate(lines) if ln.startswith("  l2: "))
    bad = "".join(lines[:i] + ["  l1: 0.2000\n"] + lines[i:])
    p = _text(tmp_path, "dup.yaml", bad.encode())
    assert main(["inspect", str(p), "--x2", "0"]) == 2
    first = next(k for k, ln in enumerate(lines) if ln.startswith("  l1: ")) + 1
    assert f"{p}: parameters.l1: duplicate key at line {i + 1} (first at line {first})" \
        in capsys.readouterr().err
    # Nested and in a flow mapping, too.
    p = _text(tmp_path, "dup2.yaml", b"features:\n  - {type: bump, height: 0.1, width: 0.2, "
              b"width: 0.3}\n")
    with pytest.raises(ConfigError, match=r"features\[0\]\.width: duplicate key twice on line 2"):
        load_terrain(p)


FILES = [
    ("nonutf8.yaml", CEDRA.read_bytes().replace(b"Planar", b"Pl\xe4nar"),
     r"<file>: not UTF-8 text \(byte 0xe4 at offset \d+\)"),
    ("deep.yaml", b"name: " + b"[" * 5000 + b"]" * 5000 + b"\n",
     r"<file>: nested deeper than 50 levels"),
    ("deep_block.yaml", b"name:\n" + b"".join(b" " * (i + 1) + b"- \n" for i in range(200)),
     r"<file>: nested deeper than 50 levels"),
    ("syntax.yaml", b"parameters: {l1: [\n", r"<file>: not valid YAML \("),
    ("two_docs.yaml", b"a: 1\n---\nb: 2\n", r"<file>: not valid YAML"),
    ("python_tag.yaml", b"a: !!python/object/apply:os.system [ls]\n", r"<file>: not valid YAML"),
    ("empty.yaml", b"", r"<top>: must be a mapping, got an empty document"),
    ("big.yaml", b"# " + b"x" * 1_000_001 + b"\n", r"<file>: larger than 1000000 bytes"),
]


@pytest.mark.parametrize("name,data,msg", FILES, ids=[f[0] for f in FILES])
def test_unreadable_files_are_one_line_errors(tmp_path, capsys, name, data, msg):
    p = _text(tmp_path, name, data)
    assert main(["inspect", str(p), "--x2", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert re.search(re.escape(str(p)) + ": " + msg, err), err


def test_a_directory_or_unreadable_file_is_a_config_error(tmp_path, capsys):
    assert main(["inspect", str(tmp_path), "--x2", "0"]) == 2
    assert f"{tmp_path}: <file>: is a directory, not a file" in capsys.readouterr().err
    if os.geteuid() != 0:  # root reads anything
        p = tmp_path / "secret.yaml"
        p.write_text("a: 1\n")
        p.chmod(0)
        with pytest.raises(ConfigError, match=r"<file>: cannot be read \(permission denied\)"):
            load_rover(p)


def _terrain(tmp_path, terrain):
    p = tmp_path / "t.yaml"
    p.write_text(terrain if isinstance(terrain, str) else yaml.safe_dump(terrain))
    return p


def _bump(**kw):
    return {"features": [{"type": "bump", "height": 0.225, "width": 0.225, "centre": 0.0, **kw}]}


BAD_TERRAINS = [
    (_bump(centre=1e9), r"features\[0\]\.centre: must be in \[-1000, 1000\] m, got 1e\+09"),
    (_bump(width=1e9), r"features\[0\]\.width: must be in \[1e-06, 100\] m, got 1e\+09"),
    (_bump(width=1e-9), r"features\[0\]\.width: must be in \[1e-06, 100\] m, got 1e-09"),
    (_bump(height=-1e3), r"features\[0\]\.height: must be in \[-10, 10\] m, got -1000"),
    (_bump(height=float("inf")), r"features\[0\]\.height: must be a finite number"),
    ({"features": [], "route": {"start": -1e9, "end": 0}},
     r"route\.start: must be in \[-1000, 1000\] m, got -1e\+09"),
    ({"features": [], "route": {"start": 0, "end": 1e9}},
     r"route\.end: must be in \[-1000, 1000\]"),
    ({"features": [], "route": {"start": -1000, "end": 1000}},
     r"route\.end: the route is 2000 m long; at most 100 m"),
    ({"features": [_bump(centre=-600)["features"][0], _bump(centre=600)["features"][0]]},
     r"features: the route of the reference wheel \[-\d+\.\d+, \d+\.\d+\] m is \d+ m long; at most "
     r"100 m; the route is derived from the features: give the terrain a `route: \{start, end\}`"),
    ({"features": [_bump()["features"][0]] * 51}, r"features: has 51 items; at most 50"),
    ({"name": "a/b", "features": []}, r"name: must be 1 to 100 printable characters"),
]


@pytest.mark.parametrize("terrain,msg", BAD_TERRAINS)
def test_bad_terrain_is_refused_with_its_limit(tmp_path, capsys, terrain, msg):
    p = _terrain(tmp_path, terrain)
    t0 = time.perf_counter()
    assert main(["inspect", str(CEDRA), "--terrain", str(p), "--x2", "0.0"]) == 2
    assert time.perf_counter() - t0 < 10  # refused, not scanned (it used to hang)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(re.escape(f"{p}: ") + msg, err), err


@pytest.mark.parametrize("centre", [0.300, 0.30005, 0.3000512345])
def test_needle_gets_the_envelope_path_wherever_it_stands(centre):
    T = Terrain((Bump(0.225, 2e-5, centre),))
    bad = T.unfollowable_ranges(0.1)
    # The same ranges relative to the centre, wherever the needle is (grid tied to the feature).
    rel = [(a - centre, b - centre) for a, b in bad]
    at_03 = Terrain((Bump(0.225, 2e-5, 0.3),))
    ref = [(a - 0.3, b - 0.3) for a, b in at_03.unfollowable_ranges(0.1)]
    assert len(rel) == 2 and np.allclose(rel, ref, rtol=0, atol=1e-12)
    assert T.min_concave_radius() == pytest.approx(at_03.min_concave_radius(), rel=1e-9)
    # Ground a wheel cannot follow is no longer refused: the path is the envelope, which over
    # a needle is the circle of radius r about its tip.
    check_route(T, (-1.0, 1.0), 0.1, "t.yaml")
    path = T.wheel_path(0.1, (-1.0, 1.0))
    assert type(path).__name__ == "EnvelopePath"
    # Its highest point, between the samples either side of the highest sample (the path is
    # sampled r/1000 apart: a sample misses the apex by up to (r/2000)²/2r = 13 nm).
    i = int(np.argmax(path.O[1]))
    s = np.linspace(path.sigma[i - 1], path.sigma[i + 1], 2001) - path.sigma[0]
    top = path.envelope.at(s)["O"][1].max()
    assert top == pytest.approx(0.225 + 0.1, abs=1e-9)


def test_followability_cost_does_not_grow_with_the_span():
    # Two features 1.9 km apart: a fixed 0.2 mm grid took 10 million samples.
    T = Terrain((Bump(0.05, 0.3, -950.0), Bump(0.05, 0.3, 950.0)), route=(-50.0, 50.0))
    t0 = time.perf_counter()
    assert T.unfollowable_ranges(0.1, (-1000.0, 1000.0)) == []
    assert T.min_concave_radius() == pytest.approx(
        Terrain((Bump(0.05, 0.3, 0.0),)).min_concave_radius(), rel=1e-9)
    assert time.perf_counter() - t0 < 2.0


def _study(tmp_path, change, name="study.yaml"):
    d = copy.deepcopy(ENERGY_D)
    d["rover"] = str(CEDRA)
    d["terrain"] = str(BUMP)
    change(d)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def _all_fixed(d):
    for spec in d["design"].values():
        spec["free"] = False


BAD_STUDIES = [
    (lambda d: d.update(rover=123),
     r"study\.yaml: rover: must be the path of a rover file, got 123"),
    (lambda d: d.update(rover=None), r"rover: must be the path of a rover file, got None"),
    (lambda d: d.update(rover=["a.yaml"]), r"rover: must be the path of a rover file"),
    (lambda d: d.update(rover=str(ROOT / "configs")), r"rover: not a file: .*configs$"),
    (lambda d: d.update(rover="nope.yaml"), r"rover: no such file: .*nope\.yaml$"),
    (lambda d: d.update(terrain=5), r"terrain: must be the path of a terrain file, got 5"),
    (lambda d: d.update(route_margin=1e6), r"route_margin: must be in \[0, 10\] m, got 1e\+06"),
    (lambda d: d.update(speed=1000), r"speed: must be in \[0\.001, 100\] m/s, got 1000"),
    (lambda d: d["solver"].update(max_iter=0.5), r"solver\.max_iter: must be an integer, got 0\.5"),
    (lambda d: d["solver"].update(compile="yes"),
     r"solver\.compile: must be true, false or auto, not 'yes'"),
    (lambda d: d["solver"].update(compile=1),
     r"solver\.compile: must be true, false or auto, not 1"),
    (lambda d: d["solver"].update(compile=None),
     r"solver\.compile: must be true, false or auto, not None"),
    (lambda d: d.update(nodes=2.5), r"study\.yaml: nodes: must be an integer, got 2\.5"),
    (lambda d: d.update(nodes=True), r"nodes: must be a number \(an integer\), got True"),
    (lambda d: d.update(nodes=5000), r"nodes: must be an integer in \[5, 1000\], got 5000"),
    (lambda d: d.update(verify_factor=1000), r"verify_factor: must be an integer in \[10, 100\]"),
    (lambda d: d.update(verify_factor=10.5), r"verify_factor: must be an integer, got 10\.5"),
    (lambda d: d["quick"].update(nodes=20.5), r"quick\.nodes: must be an integer, got 20\.5"),
    (lambda d: d["quick"].update(max_iter=1e9), r"quick\.max_iter: must be an integer in "
     r"\[1, 100000\]"),
    (lambda d: d.pop("objective"), r"study\.yaml: objective: missing"),
    (lambda d: d.update(design={}), r"design: needs at least one free parameter"),
    (_all_fixed, r"design: needs at least one free parameter"),
    (lambda d: d["design"].update(k={"lower": 0, "upper": 650}),
     r"design\.k\.lower: k is used as springs\[0\]\.stiffness and must stay > 0; give a lower "
     r"bound > 0, got 0"),
    (lambda d: d["design"].update(m_body={"upper": 30}),
     r"design\.m_body\.lower: m_body is used as bodies\.body\.mass and must stay > 0; give a "
     r"lower bound > 0, got -inf"),
    (lambda d: d["design"].update(k={"initial": -5, "free": False}),
     r"design\.k\.initial: must be > 0 \(a spring stiffness, N/m, used as springs\[0\]\.stiffness"),
    (lambda d: d["constraints"]["motor"].update(enabled="no"),
     r"constraints\.motor\.enabled: must be true or false, got 'no'"),
    (lambda d: d["constraints"]["spring_stroke"].update(min=0.4),
     r"constraints\.spring_stroke\.min: must be <= constraints\.spring_stroke\.max \(0\.3 m\)"),
    (lambda d: d.update(name="runs/../../elsewhere"), r"name: must be 1 to 100 printable"),
]


@pytest.mark.parametrize("change,msg", BAD_STUDIES)
def test_bad_study_is_refused_by_check(tmp_path, capsys, change, msg):
    p = _study(tmp_path, change)
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert re.search(msg, err), err
    assert str(p) in err


def test_study_initial_values_must_keep_every_expression_finite(tmp_path):
    r = _rover(tmp_path, lambda d: d["parameters"].update(l15=0.01) or d["points"].update(
        W2=["P_m", "theta_b", ["-l1", "-l15 + 0*(1/l15)"]]))
    p = _study(tmp_path, lambda d: d.update(rover=str(r)) or d["design"].update(
        l15={"initial": 0.0, "lower": -0.05, "upper": 0.05}))
    with pytest.raises(ConfigError, match=re.escape(f"{p}: design: points.W2[2][1]: "
                                                    "'-l15 + 0*(1/l15)' divides by zero")):
        load_study(p)


def test_integral_floats_are_integers(tmp_path):
    p = _study(tmp_path, lambda d: d.update(nodes=100.0, verify_factor=10.0))
    study, _, _ = load_study(p)
    assert study.nodes == 100 and isinstance(study.nodes, int)


def test_verification_states_are_limited(tmp_path, monkeypatch):
    import rover_opt.design.study.spec as st

    # With the shipped limits nodes <= 1000 and verify_factor <= 100 already imply the product
    # limit; it still holds if either is raised.
    monkeypatch.setattr(st, "MAX_VERIFY_FACTOR", 1000)
    p = _study(tmp_path, lambda d: d.update(nodes=1000, verify_factor=200))
    with pytest.raises(ConfigError, match=r"verify_factor: nodes x verify_factor = 1000 x 200 = "
                       r"200000 verification states; at most 100000"):
        load_study(p)


def test_study_route_derived_from_wide_features_is_refused(tmp_path):
    t = _terrain(tmp_path, {"features": [_bump(centre=-60)["features"][0],
                                         _bump(centre=60)["features"][0]]})
    p = _study(tmp_path, lambda d: d.update(terrain=str(t)))
    with pytest.raises(ConfigError, match=re.escape(f"{t}: features: the route of the reference")
                       + r".*give the terrain a `route"):
        load_study(p)


def test_assembly_error_names_the_rover_file(tmp_path, capsys):
    p = _rover(tmp_path, lambda d: d["parameters"].update(l9=0.02))
    assert main(["inspect", str(p), "--x2", "0.0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rover-opt: error: {p}: linkage cannot be assembled at x_w2 = ")
    with pytest.raises(AssemblyError) as e:
        check_rover(p)
    assert e.value.source == str(p) and e.value.loop == "four_bar"


def test_unassemblable_initial_design_names_the_study(tmp_path):
    p = _study(tmp_path, lambda d: d["design"].update(l9={"initial": 0.02, "lower": 0.01,
                                                           "upper": 0.3}))
    with pytest.raises(AssemblyError, match=re.escape(f"{p}: linkage cannot be assembled at x_w2 = "
                                                      "-1.8850 m: loop 'four_bar'")):
        check_study(p)


@pytest.mark.parametrize("path,line", [
    ("studies/cedra_energy.yaml", "ok: study cedra_energy (rover cedra, 16 free parameters, "
     "100 nodes, route [-1.885, 1.535] m)"),
    ("studies/rocker_bogie_energy.yaml", "ok: study rocker_bogie_energy (rover rocker_bogie, 5 "
     "free parameters, 100 nodes, route [-1.755, 1.715] m)"),
    ("configs/cedra.yaml", "ok: rover cedra (4 wheels, 26 parameters, terrain bump, route "
     "[-1.735, 1.385] m)"),
    ("configs/two_bumps.yaml", "ok: terrain two_bumps (2 features, checked with rover cedra, "
     "route [-1.735, 3.330] m)"),
    ("configs/flat.yaml", "ok: terrain flat (0 features, checked with rover cedra, route "
     "[-0.500, 0.500] m)"),
])
def test_check_command_prints_one_line(capsys, path, line):
    assert main(["check", str(ROOT / path)]) == 0
    assert capsys.readouterr().out == line + "\n"


def test_check_command_refusals(tmp_path, capsys):
    assert main(["check", str(ROOT / "studies" / "compare_cg_vs_dynamic.yaml")]) == 0
    assert "ok: compare compare_cg_vs_dynamic (3 studies; rovers cedra 32 kg" in \
        capsys.readouterr().out
    bad = tmp_path / "cmp.yaml"
    bad.write_text("studies: [a.yaml]\n")
    assert main(["check", str(bad)]) == 2
    assert "cmp.yaml: studies: must list at least two study files" in capsys.readouterr().err
    bad.write_text("name: x\n")
    assert main(["check", str(bad)]) == 2
    assert "or a compare file (has studies)" in capsys.readouterr().err
    assert main(["check", str(ENERGY), "--terrain", str(BUMP)]) == 2
    assert "rover-opt: error: --terrain: only for checking a rover" in capsys.readouterr().err
    assert main(["check", str(CEDRA), "--terrain", str(ROOT / "configs" / "two_bumps.yaml")]) == 0
    assert "terrain two_bumps" in capsys.readouterr().out


def test_a_huge_value_is_cut_in_the_message(tmp_path, capsys):
    p = _rover(tmp_path, lambda d: d["parameters"].update(l3="x" * 100_000))
    assert main(["inspect", str(p), "--x2", "0.0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and len(err) < 300
    assert f"{p}: parameters.l3: must be a number, got 'xxx" in err and err.endswith("...\n")


def test_unfollowable_ranges_do_not_span_flat_ground_between_features():
    # Both needles are still too sharp at the edge of their sampled support (±4.6 widths).
    T = Terrain((Bump(0.225, 2e-5, 0.0), Bump(0.225, 2e-5, 0.01)))
    bad = T.unfollowable_ranges(0.1)
    assert len(bad) == 4 and not any(a < 0.005 < b for a, b in bad)
