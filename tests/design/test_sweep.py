import json

import numpy as np
import pytest

import rover_opt.design.sweep as sweep
from rover_opt.cli import main
from rover_opt.design.sweep import is_monotone, run_pareto
from tests.common import ROOT

STUDY = ROOT / "studies" / "cedra_energy.yaml"
OBJ = ("energy", "peak_torque")


def _front(res):
    f = res.front.sort_values("idx")
    return f[["idx", "status", "nlp_a", "nlp_b", "energy_J", "peak_torque_Nm"]]


@pytest.fixture(scope="module")
def clean(energy_peak_front):
    return energy_peak_front


def test_three_point_front_is_monotone(clean):
    f = clean.front.sort_values("nlp_b", ascending=False)
    assert clean.success and list(f["status"]) == ["optimal"] * 3
    assert list(f["kind"]) == ["min_a", "eps", "min_b"]
    # One objective falls as the other rises, at the nodes and in the verified re-run.
    assert np.all(np.diff(f["nlp_a"]) > 0) and np.all(np.diff(f["nlp_b"]) < 0)
    assert np.all(np.diff(f["energy_J"]) > 0) and np.all(np.diff(f["peak_torque_Nm"]) < 0)
    assert is_monotone(clean.front)
    mid = f[f["kind"] == "eps"].iloc[0]
    assert mid["nlp_b"] <= mid["eps"] + 1e-6  # the ε bound holds


def test_resume_after_a_crash_skips_finished_points(tmp_path, clean, monkeypatch):
    real = sweep.solve_point
    calls = []

    def crash_on_second(task):
        calls.append(task.index)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(sweep, "solve_point", crash_on_second)
    out = tmp_path / "crashed"
    with pytest.raises(KeyboardInterrupt):
        run_pareto(STUDY, OBJ, 2, out=out, quick=True, progress=False)
    import sqlite3
    with sqlite3.connect(out / "store.sqlite") as db:
        assert db.execute("SELECT COUNT(*) FROM points").fetchone()[0] == 1
    calls.clear()
    monkeypatch.setattr(sweep, "solve_point", lambda t: (calls.append(t.index), real(t))[1])
    res = run_pareto(STUDY, OBJ, 2, out=out, quick=True, progress=False)
    assert sorted(calls) == [1, 2]  # point 0 was not solved again (2: the min-b helper)
    a = _front(res).reset_index(drop=True)
    b = _front(clean)
    b = b[b["idx"] < 2].reset_index(drop=True)  # two points: the three-point front's ends
    assert (a["status"] == b["status"]).all()
    assert np.allclose(a[["nlp_a", "nlp_b"]], b[["nlp_a", "nlp_b"]], rtol=1e-9)
    calls.clear()
    run_pareto(STUDY, OBJ, 2, out=out, quick=True, progress=False)
    assert calls == []  # everything finished: nothing to do


def test_dask_and_process_pool_give_the_same_front(tmp_path, clean):
    pytest.importorskip("dask.distributed")
    # Two points (the ends and the helper): the executors, not the front, are under test.
    pool = run_pareto(STUDY, OBJ, 2, out=tmp_path / "pool", quick=True, progress=False,
                      workers=2)
    dsk = run_pareto(STUDY, OBJ, 2, out=tmp_path / "dask", quick=True, progress=False,
                     workers=2, executor="dask")
    cols = ["nlp_a", "nlp_b", "energy_J"]
    a, b = (_front(r).reset_index(drop=True) for r in (dsk, pool))
    c = _front(clean)
    c = c[c["idx"] < 2].reset_index(drop=True)  # the same two points of the three-point front
    assert list(a["idx"]) == [0, 1]
    # Same worker count, same warm starts: the same numbers on both executors.
    assert (a["status"] == b["status"]).all()
    assert np.allclose(a[cols], b[cols], rtol=1e-10)
    # With one worker the warm starts differ, so the front agrees to the solver's tolerance.
    assert np.allclose(a[cols], c[cols], rtol=1e-4)


def test_run_pareto_from_python_writes_what_the_cli_writes(tmp_path, clean, capsys):
    out = clean.folder
    names = ("front.csv", "front.png", "summary.json", "store.sqlite")
    for f in names:
        assert (out / f).stat().st_size > 0, f
    from_python = {f: (out / f).read_bytes() for f in ("front.csv", "summary.json")}
    s = json.loads(from_python["summary.json"])
    assert s == clean.summary and s["optimal"] == 3 and s["monotone"] is True
    # The CLI on the finished folder resumes, computes nothing and writes the same files.
    import rover_opt.design.sweep as sweep_mod

    def no_solving(task):
        raise AssertionError(f"point {task.index} solved again")

    mp = pytest.MonkeyPatch()
    mp.setattr(sweep_mod, "solve_point", no_solving)
    try:
        assert main(["pareto", str(STUDY), "--objectives", "energy,peak_torque", "--points",
                     "3", "--quick", "--out", str(out), "--quiet"]) == 0
    finally:
        mp.undo()
    assert {f: (out / f).read_bytes() for f in ("front.csv", "summary.json")} == from_python


def test_cli_writes_front_files_and_csv(tmp_path, clean, capsys):
    out = clean.folder
    csv = tmp_path / "all.csv"
    assert main(["pareto", str(STUDY), "--objectives", "energy,peak_torque", "--points", "3",
                 "--quick", "--out", str(out), "--csv", str(csv), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["optimal"] == 3 and s["monotone"] is True
    assert (out / "front.png").stat().st_size > 0
    import pandas as pd
    assert len(pd.read_csv(csv)) == 4 and len(pd.read_csv(out / "front.csv")) == 3


@pytest.mark.parametrize("args,msg", [
    (["--objectives", "energy,comfort"], "unknown objective 'comfort'"),
    (["--objectives", "energy"], "give two objectives"),
    (["--points", "1"], "argument --points: must be from 2 to 201, got 1"),
    (["--workers", "0"], "argument --workers: must be from 1 to 64, got 0"),
    (["--points", "2.5"], "argument --points: must be a whole number, got '2.5'"),
    (["--objectives", "energy,energy"], "two different objectives"),
])
def test_bad_sweep_arguments(tmp_path, capsys, args, msg):
    assert main(["pareto", str(STUDY), "--quick", "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err
    assert msg in err and len(err.strip().splitlines()) == 1


def test_store_of_another_study_is_refused_and_unchanged(clean, capsys):
    db = clean.folder / "store.sqlite"
    before = db.read_bytes()
    code = main(["pareto", str(STUDY), "--objectives", "energy,cg_straightness", "--points", "3",
                 "--quick", "--out", str(clean.folder), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert "made by `rover-opt pareto` for cedra_energy; for different settings" in err
    assert "--force" in err and "--out" in err and len(err.strip().splitlines()) == 1
    assert db.read_bytes() == before


@pytest.mark.slow
def test_compare_cg_vs_dynamic(tmp_path):
    import yaml

    from rover_opt.design.compare import run_compare
    # The shipped file with its climbs off (test_topologies.py checks the climb columns) and
    # two workers.
    spec = yaml.safe_load((ROOT / "studies" / "compare_cg_vs_dynamic.yaml").read_text())
    spec["studies"] = [str(ROOT / "studies" / p) for p in spec["studies"]]
    spec["climb"] = False
    (tmp_path / "cmp.yaml").write_text(yaml.safe_dump(spec))
    res = run_compare(tmp_path / "cmp.yaml", out=tmp_path / "cmp", quick=True, progress=False,
                      workers=2)
    assert "climb_height_over_r_optimal" not in res.table
    assert set(res.table["rover"]) == {"cedra"}
    t = res.table.set_index("design")
    assert list(t.index) == ["initial", "cedra_cg_straightness", "cedra_energy",
                             "cedra_peak_torque"]
    assert res.success
    # Each design is best on its own metric.
    assert t["energy_J"].idxmin() == "cedra_energy"
    assert t["peak_torque_Nm"].idxmin() == "cedra_peak_torque"
    assert t["cg_straightness_m"].idxmin() == "cedra_cg_straightness"
    assert (res.folder / "compare.png").stat().st_size > 0


def test_compiling_the_callbacks_is_one_decision_for_every_worker():
    """Under solver.compile: auto the parent decides from a worker's share of the points
    left (not from what a worker's cache holds); true and false are kept."""
    from types import SimpleNamespace

    from rover_opt.design.nlp.transcription import COMPILE_PAYS
    from rover_opt.design.sweep import _Sweep

    def decide(compile_, nodes, points, workers, finished=0):
        sw = _Sweep(SimpleNamespace(compile=compile_, nodes=nodes), "s.yaml", "fp", "h",
                    ("energy", "peak_torque"), points, workers, False, False)
        return sw.compiled(finished)

    assert decide("auto", 100, 11, 1) is (100 * 12 >= COMPILE_PAYS)
    assert decide("auto", 30, 5, 2) is False
    assert decide("auto", 100, 23, 1) is True
    assert decide("auto", 100, 23, 1, finished=20) is False  # a resume with 4 left
    assert decide(True, 30, 3, 2) is True and decide(False, 100, 50, 1) is False
