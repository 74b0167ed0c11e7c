"""`rover-opt soil-wheel`: the library's numbers, one-line errors, and its run folder."""

import csv
import json
import re

import pytest
import yaml

from rover_opt.cli import main
from rover_opt.ground.soil import presets
from rover_opt.ground.wheel_soil import wheel_in_soil

WHEEL = ["--radius", "0.15", "--width", "0.1", "--load", "100"]


def test_json_equals_the_library(capsys):
    argv = ["soil-wheel", "--soil", "lete_sand", *WHEEL, "--slip=-0.2,0,0.3",
            "--grousers", "12,0.01", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["slip"] for r in out] == [-0.2, 0.0, 0.3]
    for r in out:
        lib = wheel_in_soil(presets()["lete_sand"], 0.15, 0.1, 100.0, r["slip"], (12, 0.01))
        assert r["drawbar_pull_N"] == pytest.approx(lib.drawbar_pull_N, rel=1e-12)
        assert r["torque_Nm"] == pytest.approx(lib.torque_Nm, rel=1e-12)
        assert r["sinkage_m"] == pytest.approx(lib.sinkage_m, rel=1e-12)
        assert r["entry_angle_rad"] == pytest.approx(lib.entry_angle_rad, rel=1e-12)


def test_the_table(capsys):
    assert main(["soil-wheel", "--soil", "dry_sand", *WHEEL, "--slip", "0.2"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 and lines[0].split()[0] == "slip"
    dp = wheel_in_soil(presets()["dry_sand"], 0.15, 0.1, 100.0, 0.2).drawbar_pull_N
    assert float(lines[1].split()[1]) == pytest.approx(dp, rel=1e-3)


def test_out_writes_csv_and_png_and_refuses_an_existing_folder(tmp_path, capsys):
    out = tmp_path / "run"
    base = ["soil-wheel", "--soil", "lunar_nominal", *WHEEL]
    assert main([*base, "--slip", "0,0.4", "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "soil_wheel.csv").open()))
    assert list(rows[0]) == ["slip", "drawbar_pull_N", "torque_Nm", "sinkage_m",
                             "entry_angle_rad"]
    lib = wheel_in_soil(presets()["lunar_nominal"], 0.15, 0.1, 100.0, 0.4)
    assert float(rows[1]["drawbar_pull_N"]) == pytest.approx(lib.drawbar_pull_N, rel=1e-12)
    assert (out / "soil_wheel.png").read_bytes()[:4] == b"\x89PNG"
    before = (out / "soil_wheel.csv").read_bytes()
    capsys.readouterr()
    assert main([*base, "--slip", "0.1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--force" in err
    assert (out / "soil_wheel.csv").read_bytes() == before
    assert main([*base, "--slip", "0.1", "--out", str(out), "--force"]) == 0
    assert len(list(csv.DictReader((out / "soil_wheel.csv").open()))) == 1
    assert not [p for p in tmp_path.iterdir() if "partial" in p.name]


def _file(tmp_path, doc):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(doc))
    return str(p)


BAD = [
    (["--soil", "dry_sand", "--radius", "nan", "--width", "0.1", "--load", "100"],
     r"argument --radius: must be a finite number"),
    (["--soil", "dry_sand", "--radius", "0.15", "--width", "-0.1", "--load", "100"],
     r"argument --width: must be in \(0, 5\]"),
    (["--soil", "dry_sand", *WHEEL[:-1], "0"], r"argument --load: must be in \(0, 1e\+06\]"),
    (["--soil", "dry_sand", *WHEEL, "--slip", "1"], r"--slip: each slip must be a finite"),
    (["--soil", "dry_sand", *WHEEL, "--slip", "0.1,nan"], r"--slip: each slip must be a fin"),
    (["--soil", "dry_sand", *WHEEL, "--slip", "0.1,x"], r"--slip: must be numbers in"),
    (["--soil", "dry_sand", *WHEEL, "--slip", ",".join(["0.1"] * 201)],
     r"--slip: give 1 to 200 slips, got 201"),
    (["--soil", "clay", *WHEEL], r"--soil: unknown soil 'clay': give a preset \(dry_sand, "),
    (["--soil", "dry_sand", *WHEEL, "--grousers", "12"], r"--grousers: must be a whole count"),
    (["--soil", "dry_sand", *WHEEL, "--grousers", "1.5,0.01"], r"--grousers: must be a whole"),
    (["--soil", "dry_sand", *WHEEL, "--grousers", "12,0.5"],
     r"--grousers: the height must be a finite number in \[0, 0\.15\] m"),
    (["--soil", "soft_sand", *WHEEL[:-1], "1000"],
     r"--load: 1000 N sinks the wheel to its axle at slip 0 .* at most 256\.2 N"),
]


@pytest.mark.parametrize("argv,msg", BAD)
def test_bad_inputs_are_one_line_errors(capsys, argv, msg):
    assert main(["soil-wheel", *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("rover-opt: error: "), err
    assert "Traceback" not in err and re.search(msg, err), err


@pytest.mark.parametrize("doc,msg", [
    ({"soils": {}}, r"s\.yaml: soils: unknown key; allowed: soil"),
    ({"soil": {"n": 1.0}}, r"s\.yaml: soil\.k_c: missing"),
    ({"soil": {"n": 1.0, "k_c": 0, "k_phi": 1e6, "cohesion": 0, "friction_angle": 30,
               "shear_modulus": -1}}, r"s\.yaml: soil\.shear_modulus: must be in"),
])
def test_a_bad_soil_file_names_the_key(tmp_path, capsys, doc, msg):
    assert main(["soil-wheel", "--soil", _file(tmp_path, doc), *WHEEL]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and re.search(msg, err), err


def test_a_slip_list_may_start_with_a_minus(capsys):
    """`--slip -0.3,0.2` (a value argparse would take for an option) reads as the list."""
    import json

    from rover_opt.cli import main

    base = ["soil-wheel", "--soil", "lete_sand", *WHEEL, "--json"]
    assert main([*base, "--slip", "-0.3,0.2"]) == 0
    spaced = json.loads(capsys.readouterr().out)
    assert main([*base, "--slip=-0.3,0.2"]) == 0
    assert json.loads(capsys.readouterr().out) == spaced
    assert [r["slip"] for r in spaced] == [-0.3, 0.2]
    assert spaced[0]["drawbar_pull_N"] < 0 < spaced[1]["drawbar_pull_N"]
