"""Inputs and situations a hostile tester found: each must be a one-line error (exit 2) or
behave as promised, quickly and without losing an older result."""

import json
import os
import re
import subprocess
import sys

import pytest
import yaml

from rover_opt.cli import main
from rover_opt.core.errors import ArgumentError
from tests.common import CEDRA, ROOT

ENERGY = ROOT / "studies" / "cedra_energy.yaml"


def _study(tmp_path, change, name="study.yaml"):
    d = yaml.safe_load(ENERGY.read_text())
    d["rover"] = str(ROOT / "configs" / "cedra.yaml")
    d["terrain"] = str(ROOT / "configs" / "bump.yaml")
    change(d)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(d))
    return p


def _refused(capsys, argv, pattern):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert re.search(pattern, err), err


def test_an_alias_bomb_is_refused_at_once(tmp_path, capsys):
    p = tmp_path / "bomb.yaml"
    levels = ["&a0 ['xxxxxxxxxx', 'xxxxxxxxxx', 'xxxxxxxxxx']"]
    levels += [f"&a{i} [*a{i - 1}, *a{i - 1}, *a{i - 1}]" for i in range(1, 12)]
    p.write_text(f"speed: [{', '.join(levels)}]\n")
    _refused(capsys, ["check", str(p)], r"bomb\.yaml: <file>: its aliases \(\*name\) expand "
             r"to more than 100000 values \(line 1\)")
    # A few aliases, as PyYAML writes for shared objects, are fine.
    shared = {"type": "bump", "height": 0.05, "width": 0.3, "centre": 0.0}
    t = tmp_path / "t.yaml"
    t.write_text(yaml.safe_dump({"features": [shared, shared]}))
    assert "*id001" in t.read_text()
    assert main(["check", str(t)]) == 0
    r = tmp_path / "r.yaml"
    r.write_text("a: &x [1, *x]\n")
    _refused(capsys, ["check", str(r)], r"an alias refers to the value that contains it")


@pytest.mark.parametrize("content,pattern", [
    (b"name: a\x00b\n", r"<file>: not valid YAML \(.*#x0000"),
    (b"nodes: " + b"9" * 5001 + b"\n", r"<file>: a value cannot be read \(Exceeds the limit"),
])
def test_unreadable_values_are_one_line_errors(tmp_path, capsys, content, pattern):
    p = tmp_path / "s.yaml"
    p.write_bytes(content)
    _refused(capsys, ["check", str(p)], pattern)


def test_a_pipe_or_a_device_is_not_read(tmp_path, capsys):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    _refused(capsys, ["check", str(fifo)], r"fifo\.yaml: <file>: not a regular file")
    _refused(capsys, ["inspect", str(CEDRA), "--terrain", str(fifo), "--x2", "0"],
             r"not a regular file")
    _refused(capsys, ["check", "/dev/zero"], r"not a regular file")


def test_a_symlink_loop_named_by_a_study_is_an_input_error(tmp_path, capsys):
    (tmp_path / "loop1").symlink_to(tmp_path / "loop2")
    (tmp_path / "loop2").symlink_to(tmp_path / "loop1")
    p = _study(tmp_path, lambda d: d.update(rover=str(tmp_path / "loop1")))
    _refused(capsys, ["check", str(p)], r"study\.yaml: rover: cannot be resolved")


@pytest.mark.parametrize("change,pattern", [
    (lambda d: d["constraints"].update(friction={"mu": 1e300}),
     r"constraints\.friction\.mu: must be > 0 and <= 10"),
    (lambda d: d["constraints"].update(clearance={"min": 1e9}),
     r"constraints\.clearance\.min: must be in \[0, 10\] m"),
    (lambda d: d["constraints"].update(envelope={"length": 1e9, "height": 0.6}),
     r"constraints\.envelope\.length: must be > 0 and <= 1000 m"),
    (lambda d: d.update(speed=1e-300), r"speed: must be in \[0\.001, 100\] m/s"),
    (lambda d: d.update(objective={"energy": 1e300}),
     r"objective\.energy: must be in \[0, 1e\+06\]"),
    (lambda d: d["solver"].update(tol=1e-300), r"solver\.tol: must be in \[1e-12, 0\.1\]"),
    (lambda d: d["design"]["l1"].update(upper=1e300), r"design\.l1\.upper: must be in "),
    (lambda d: d.update(name="-rf"), r"name: must be 1 to 100 printable characters"),
    (lambda d: d.update(name=" "), r"name: must be 1 to 100 printable characters"),
    (lambda d: d.update(name="~"), r"name: must be 1 to 100 printable characters"),
])
def test_absurd_study_values_are_refused(tmp_path, capsys, change, pattern):
    _refused(capsys, ["check", str(_study(tmp_path, change))], pattern)


def test_a_compare_checks_every_study_before_solving_any(tmp_path, capsys, monkeypatch):
    import rover_opt.design.compare.run as compare

    bad = _study(tmp_path, lambda d: d.update(nodes=2.5), "bad.yaml")
    spec = tmp_path / "cmp.yaml"
    spec.write_text(f"name: cmp\nstudies: [{ENERGY}, {bad}]\n")
    monkeypatch.setattr(compare, "run_study", lambda *a, **k: pytest.fail("solved first"))
    _refused(capsys, ["compare", str(spec), "--quick", "--out", str(tmp_path / "c")],
             r"bad\.yaml: nodes: must be an integer")
    spec.write_text(f"name: cmp\nstudies: [{ENERGY}, cmp.yaml]\n")
    _refused(capsys, ["compare", str(spec), "--out", str(tmp_path / "c")],
             r"studies\[1\]: is this compare file itself")


def test_an_unwritable_run_folder_is_refused_before_the_work(tmp_path, capsys, monkeypatch):
    import rover_opt.design.study.pipeline as study

    monkeypatch.setattr(study, "_solve_and_verify", lambda *a: pytest.fail("solved first"))
    _refused(capsys, ["study", str(ENERGY), "--quick", "--out", "/proc/rover-opt/run"],
             r"/proc/rover-opt/run: cannot make the run folder here")


@pytest.mark.parametrize("kw,pattern", [
    ({"objectives": "energy,peak_torque"}, r"^objectives: give two objectives"),
    ({"points": 2.5}, r"^points: must be a whole number, got '2\.5'"),
    ({"points": "3"}, r"^points: must be a whole number"),
    ({"workers": 1.5}, r"^workers: must be a whole number"),
    ({"executor": "threads"}, r"^executor: must be pool or dask, got 'threads'"),
])
def test_run_pareto_refuses_bad_arguments_before_writing(tmp_path, kw, pattern):
    from rover_opt.design.sweep import run_pareto

    args = {"objectives": ("energy", "peak_torque"), "points": 3, **kw}
    # From Python the error names the parameter; the CLI reports it as its flag (--points).
    with pytest.raises(ArgumentError, match=pattern):
        run_pareto(ENERGY, args.pop("objectives"), args.pop("points"), out=tmp_path / "p",
                   quick=True, progress=False, **args)
    assert not (tmp_path / "p").exists()


def test_an_interrupted_forced_sweep_keeps_the_old_folder(tmp_path, monkeypatch):
    import rover_opt.design.sweep as sweep

    out = tmp_path / "victim"
    assert main(["simulate", str(CEDRA), "--out", str(out), "--step", "0.05", "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(task):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep, "solve_point", interrupted)
    assert main(["pareto", str(ENERGY), "--quick", "--points", "2", "--out", str(out),
                 "--force", "--quiet"]) == 130
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["victim"]


def test_a_closed_stdout_is_not_an_internal_error():
    r = subprocess.run([sys.executable, "-m", "rover_opt.cli", "inspect", str(CEDRA), "--x2",
                        "0", "--json"], cwd=ROOT, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True, env={**os.environ, "MPLBACKEND": "Agg"},
                       pass_fds=(), close_fds=True, preexec_fn=lambda: os.close(1))
    assert r.returncode == 0 and "internal error" not in r.stderr, r.stderr


def test_the_store_gets_the_umask(tmp_path):
    from rover_opt.design.store import Store

    old = os.umask(0o002)
    try:
        Store(tmp_path / "s.sqlite", "h", {}).close()
    finally:
        os.umask(old)
    assert ((tmp_path / "s.sqlite").stat().st_mode & 0o777) == 0o664


def test_minus_zero_speed_reads_as_zero(capsys):
    assert main(["inspect", str(CEDRA), "--x2", "0", "--u", "-0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["u"] == 0.0
