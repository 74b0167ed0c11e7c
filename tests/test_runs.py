"""Run folders: owned by the command and study that made them, staged, never overwritten
without --force, cleaned of stale partials, with the user's umask."""

import json
import os
import subprocess
import sys

import pytest

from rover_opt.cli import main
from rover_opt.runs import (
    MARKER,
    RunFolderExists,
    RunOwner,
    check_writable,
    read_owner,
    remove_stale_partials,
    staged_folder,
)

from .conftest import CEDRA, ROOT

ENERGY = ROOT / "studies" / "cedra_energy.yaml"


def test_a_folder_of_another_command_is_refused_and_left_alone(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", str(CEDRA), "--out", str(out), "--step", "0.02", "--quiet"]) == 0
    assert read_owner(out) == RunOwner("simulate", "cedra")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    # A sweep may not write into a simulation's folder (it replaced summary.json before).
    assert main(["pareto", str(ENERGY), "--quick", "--points", "2", "--out", str(out),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (f"rover-opt: error: {out}: the run folder exists (made by `rover-opt "
                           "simulate` for cedra); pass --force to replace it, or --out DIR to "
                           "write elsewhere")
    assert main(["study", str(ENERGY), "--quick", "--out", str(out), "--quiet"]) == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_the_default_folder_message_names_the_folder_and_both_ways_on(tmp_path, monkeypatch,
                                                                       capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs" / "cedra_energy").mkdir(parents=True)
    (tmp_path / "runs" / "cedra_energy" / "notes.txt").write_text("mine")
    assert main(["study", str(ENERGY), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "runs/cedra_energy: the run folder exists (not made by rover-opt)" in err
    assert "pass --force to replace it, or --out DIR to write elsewhere" in err
    assert (tmp_path / "runs" / "cedra_energy" / "notes.txt").read_text() == "mine"


def test_staged_folder_keeps_the_old_one_when_the_new_run_fails(tmp_path):
    final = tmp_path / "r"
    owner = RunOwner("test", "s")
    with staged_folder(final, owner, force=False) as tmp:
        (tmp / "a.txt").write_text("old")
    with pytest.raises(RunFolderExists):
        with staged_folder(final, owner, force=False):
            pass
    with pytest.raises(RuntimeError):
        with staged_folder(final, owner, force=True) as tmp:
            (tmp / "a.txt").write_text("new")
            raise RuntimeError("the run failed")
    assert (final / "a.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # no partial left
    with staged_folder(final, owner, force=True) as tmp:
        (tmp / "a.txt").write_text("new")
    assert (final / "a.txt").read_text() == "new" and (final / MARKER).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_stale_partial_folders_of_dead_processes_are_removed(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    stale = tmp_path / f".r.partial-{dead}-abcd"
    stale.mkdir()
    mine = tmp_path / f".r.partial-{os.getpid()}-efgh"
    mine.mkdir()
    other = tmp_path / ".s.partial-1-zz"  # another folder's: not ours to judge
    other.mkdir()
    assert remove_stale_partials(tmp_path / "r") == [stale]
    assert not stale.exists() and mine.exists() and other.exists()


@pytest.mark.parametrize("mask", [0o022, 0o027])
def test_run_folders_get_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        with staged_folder(tmp_path / "r", RunOwner("test", "s"), force=False) as tmp:
            (tmp / "sub").mkdir()
            (tmp / "sub" / "f.csv").write_text("x")
            (tmp / "g.json").write_text("{}")
    finally:
        os.umask(old)
    r = tmp_path / "r"
    assert (r.stat().st_mode & 0o777) == 0o777 & ~mask
    assert ((r / "sub").stat().st_mode & 0o777) == 0o777 & ~mask
    for f in (r / "sub" / "f.csv", r / "g.json", r / MARKER):
        assert (f.stat().st_mode & 0o777) == 0o666 & ~mask, f


def test_resume_only_the_same_sweep(tmp_path):
    owner = RunOwner("pareto", "s", "hash1")
    with staged_folder(tmp_path / "p", owner, force=False):
        pass
    assert check_writable(tmp_path / "p", owner, force=False, resume=True) is True
    with pytest.raises(RunFolderExists, match="for different settings"):
        check_writable(tmp_path / "p", RunOwner("pareto", "s", "hash2"), False, resume=True)
    with pytest.raises(RunFolderExists, match="made by `rover-opt pareto` for s"):
        check_writable(tmp_path / "p", RunOwner("study", "s"), False)
    assert check_writable(tmp_path / "p", RunOwner("study", "s"), True) is False


def test_a_failed_compare_keeps_the_old_folder(tmp_path, capsys, monkeypatch):
    import rover_opt.compare as compare

    spec = tmp_path / "cmp.yaml"
    peak = ROOT / "studies" / "cedra_peak_torque.yaml"
    spec.write_text(f"name: cmp\nstudies: [{ENERGY}, {peak}]\n")
    out = tmp_path / "cmp"
    out.mkdir()
    (out / "compare.csv").write_text("old results")
    (out / MARKER).write_text(json.dumps({"command": "compare", "study": "cmp"}))
    calls = []

    def fails_on_second(path, **kw):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(path, **kw)

    real = compare.run_study
    monkeypatch.setattr(compare, "run_study", fails_on_second)
    assert main(["compare", str(spec), "--quick", "--out", str(out), "--force", "--quiet"]) == 130
    assert (out / "compare.csv").read_text() == "old results"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cmp", "cmp.yaml"]
