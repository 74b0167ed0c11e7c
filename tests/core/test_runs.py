"""Run folders: owned by the command and study that made them, staged, never overwritten
without --force, cleaned of stale partials, with the user's umask."""

import json
import os
import subprocess
import sys

import pytest

from rover_opt.cli import main
from rover_opt.core.runs import (
    MARKER,
    RunFolderExists,
    RunOwner,
    check_writable,
    read_owner,
    remove_stale_partials,
    staged_folder,
)
from tests.common import CEDRA, ROOT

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
    assert err.strip() == ("rover-opt: error: runs/cedra_energy: the run folder exists (not made "
                           "by rover-opt; --force replaces only run folders rover-opt made); use "
                           "--out DIR to write elsewhere")
    # --force does not delete a folder of the user's own either (think `--out .`).
    assert main(["study", str(ENERGY), "--quiet", "--force"]) == 2
    assert main(["pareto", str(ENERGY), "--quick", "--points", "2", "--force", "--quiet",
                 "--out", str(tmp_path / "runs" / "cedra_energy")]) == 2
    assert (tmp_path / "runs" / "cedra_energy" / "notes.txt").read_text() == "mine"
    capsys.readouterr()
    # Its own folder, the message gives both ways on.
    (tmp_path / "runs" / "cedra_energy" / "notes.txt").unlink()
    with staged_folder(tmp_path / "runs" / "cedra_energy", RunOwner("study", "cedra_energy"),
                       force=True):
        pass
    assert main(["study", str(ENERGY), "--quiet"]) == 2
    assert ("runs/cedra_energy: the run folder exists (made by `rover-opt study` for "
            "cedra_energy); pass --force to replace it, or --out DIR to write elsewhere"
            in capsys.readouterr().err)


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
    other = tmp_path / f".s.partial-{dead}-zz"  # another folder's: not ours to judge
    other.mkdir()
    assert remove_stale_partials(tmp_path / "r") == [stale]
    assert not stale.exists() and mine.exists() and other.exists()


def test_an_old_folder_moved_aside_by_a_killed_run_is_put_back(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    aside = tmp_path / f".r.old-{dead}-abcd"  # killed between moving r aside and replacing it
    aside.mkdir()
    (aside / "summary.json").write_text("old")
    remove_stale_partials(tmp_path / "r")
    assert (tmp_path / "r" / "summary.json").read_text() == "old" and not aside.exists()


def test_a_folder_written_meanwhile_by_another_run_is_not_replaced(tmp_path):
    final, owner = tmp_path / "r", RunOwner("test", "s")
    with pytest.raises(RunFolderExists, match="written by another run meanwhile"):
        with staged_folder(final, owner, force=False) as tmp:
            (tmp / "a.txt").write_text("mine")
            final.mkdir()  # another run of the same command finished first
            (final / "a.txt").write_text("theirs")
    assert (final / "a.txt").read_text() == "theirs"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_a_failed_swap_puts_the_old_folder_back(tmp_path, monkeypatch):
    import rover_opt.core.runs as runs

    final, owner = tmp_path / "r", RunOwner("test", "s")
    with staged_folder(final, owner, force=False) as tmp:
        (tmp / "a.txt").write_text("old")
    real, calls = os.rename, []

    def second_fails(a, b):
        calls.append((a, b))
        if len(calls) == 2:  # the old folder is aside, the new one fails to move in
            raise OSError(28, "No space left on device")
        return real(a, b)

    monkeypatch.setattr(runs.os, "rename", second_fails)
    with pytest.raises(OSError):
        with staged_folder(final, owner, force=True) as tmp:
            (tmp / "a.txt").write_text("new")
    monkeypatch.setattr(runs.os, "rename", real)
    assert (final / "a.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_unwritable_outputs_are_one_line_errors(tmp_path, capsys):
    assert main(["simulate", str(CEDRA), "--out", "/proc/rover-opt-test", "--step", "0.05",
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "/proc" in err and "Traceback" not in err
    assert main(["pareto", str(ENERGY), "--quick", "--points", "2", "--out",
                 str(tmp_path / "p"), "--csv", str(tmp_path), "--quiet"]) == 2
    assert f"--csv: {tmp_path} is a folder; give a file name" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()  # refused before the sweep started
    assert main(["draw", str(CEDRA), "--out", "/proc/rover-opt.png"]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_errors_cross_process_boundaries():
    """A worker's ConfigError must reach the parent as itself (exit 2), not as a dead pool."""
    import pickle

    from rover_opt.core.errors import ArgumentError, AssemblyError, ConfigError, FlagError

    for e in (ConfigError("s.yaml", "nodes", "must be a number"),
              AssemblyError("four_bar", -1.7, "residual 1e-3 m", "c.yaml", "x_w2"),
              FlagError("--points", "must be from 2 to 201"),
              ArgumentError("points", "must be from 2 to 201"),
              RunFolderExists(ROOT, RunOwner("study", "s"), "why")):
        back = pickle.loads(pickle.dumps(e))
        assert type(back) is type(e) and str(back) == str(e)


def test_a_compare_name_cannot_escape_the_runs_folder(tmp_path, capsys):
    for name in ('""', "../elsewhere", ".hidden"):
        spec = tmp_path / "cmp.yaml"
        peak = ROOT / "studies" / "cedra_peak_torque.yaml"
        spec.write_text(f"name: {name}\nstudies: [{ENERGY}, {peak}]\n")
        assert main(["compare", str(spec), "--quick", "--quiet"]) == 2
        assert "cmp.yaml: name: must be 1 to 100 printable characters" in capsys.readouterr().err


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
    import rover_opt.design.compare.run as compare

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
