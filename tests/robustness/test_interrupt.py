"""Ctrl-C is as safe as a crash: a real SIGINT sent to the command while Ipopt runs stops it
within a second or two with exit code 130, leaves no result for the interrupted work, and a
rerun finishes with what an uninterrupted run gives."""

import os
import select
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np

from rover_opt.design.sweep import run_pareto
from tests.common import ROOT, default_sigint

ENERGY = ROOT / "studies" / "cedra_energy.yaml"


def _start(*args: str) -> subprocess.Popen:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.Popen([sys.executable, "-m", "rover_opt.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=default_sigint)


def _wait_for(p: subprocess.Popen, text: bytes, timeout: float = 60.0) -> bytes:
    """Read the child's stderr until ``text`` appears (progress bars are not line-based)."""
    buf, t0 = b"", time.monotonic()
    while text not in buf:
        assert time.monotonic() - t0 < timeout, buf.decode(errors="replace")[-2000:]
        r, _, _ = select.select([p.stderr], [], [], 1.0)
        if r:
            chunk = os.read(p.stderr.fileno(), 65536)
            assert chunk, f"exited early ({p.poll()}): {buf.decode(errors='replace')[-2000:]}"
            buf += chunk
    return buf


def _interrupt(p: subprocess.Popen) -> tuple[float, int, str]:
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    return time.monotonic() - t0, p.returncode, err.decode(errors="replace")


def test_ctrl_c_during_a_study_stops_ipopt_and_writes_nothing(tmp_path):
    out = tmp_path / "run"
    p = _start("study", str(ENERGY), "--out", str(out))
    _wait_for(p, b"Ipopt:")           # the solve's progress bar is up
    _wait_for(p, b"violation")        # and Ipopt has reported an iteration
    secs, code, err = _interrupt(p)
    assert code == 130 and secs < 3.0, (code, secs, err[-500:])
    assert err.rstrip().endswith("rover-opt: interrupted") and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # no run folder, no partial one


def _stored(db) -> list[tuple]:
    if not db.exists():
        return []
    with sqlite3.connect(db) as c:
        try:
            return c.execute("SELECT idx, kind, status FROM points ORDER BY idx").fetchall()
        except sqlite3.OperationalError:
            return []


def test_ctrl_c_during_a_sweep_stores_no_interrupted_point_and_the_rerun_finishes(
        tmp_path, energy_peak_front):
    args = (ENERGY, ("energy", "peak_torque"), 3)
    clean = energy_peak_front
    out = tmp_path / "cut"
    p = _start("pareto", str(ENERGY), "--quick", "--points", "3", "--out", str(out))
    t0 = time.monotonic()
    while len(_stored(out / "store.sqlite")) < 1:   # the first point is in, the next one runs
        assert p.poll() is None and time.monotonic() - t0 < 120
        time.sleep(0.05)
    time.sleep(0.5)
    secs, code, err = _interrupt(p)
    assert code == 130 and secs < 3.0, (code, secs, err[-500:])
    rows = _stored(out / "store.sqlite")
    assert 1 <= len(rows) < 4 and all(s == "optimal" for _, _, s in rows), rows
    # The rerun resumes and ends where an uninterrupted run ends.
    res = run_pareto(*args, out=out, quick=True, progress=False)
    a = res.front.sort_values("idx")[["idx", "status", "nlp_a", "nlp_b"]].reset_index(drop=True)
    b = clean.front.sort_values("idx")[["idx", "status", "nlp_a", "nlp_b"]].reset_index(drop=True)
    assert (a["status"] == "optimal").all() and (a["status"] == b["status"]).all()
    assert np.allclose(a[["nlp_a", "nlp_b"]], b[["nlp_a", "nlp_b"]], rtol=1e-9, atol=0)


def test_ctrl_c_stops_a_two_worker_sweep_at_once(tmp_path):
    out = tmp_path / "cut"
    p = _start("pareto", str(ENERGY), "--quick", "--points", "3", "--workers", "2", "--out",
               str(out))
    _wait_for(p, b"pareto energy-peak_torque")
    time.sleep(3.0)  # both workers are solving their first point
    secs, code, err = _interrupt(p)
    assert code == 130 and secs < 3.0, (code, secs, err[-500:])
    assert err.strip().splitlines()[-1] == "rover-opt: interrupted", err[-500:]
    assert "Traceback" not in err and "leaked" not in err
    # Only finished points are stored (both ends may have finished in those 3 s).
    rows = _stored(out / "store.sqlite")
    assert len(rows) <= 4 and all(s == "optimal" for _, _, s in rows), rows


def test_sigterm_stops_a_two_worker_compare_and_its_workers(tmp_path):
    """A plain `kill` is as safe as Ctrl-C: exit 130, no folder, no worker left running."""
    spec = tmp_path / "cmp.yaml"
    spec.write_text(f"studies: [{ROOT / 'studies' / 'rocker_bogie_energy.yaml'}, "
                    f"{ROOT / 'studies' / 'six_wheeler_energy.yaml'}]\n"
                    "objectives: [energy]\nclimb: false\n")
    out = tmp_path / "run"
    p = _start("compare", str(spec), "--quick", "--workers", "2", "--out", str(out))
    t0 = time.monotonic()
    while len(subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True
                             ).stdout.split()) < 2:  # the workers are up
        assert p.poll() is None and time.monotonic() - t0 < 30
        time.sleep(0.1)
    time.sleep(3.0)  # and solving
    children = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True
                              ).stdout.split()
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    secs = time.monotonic() - t0
    err = err.decode(errors="replace")
    assert p.returncode == 130 and secs < 5.0, (p.returncode, secs, err[-500:])
    assert "Traceback" not in err
    assert [f.name for f in tmp_path.iterdir()] == ["cmp.yaml"]
    time.sleep(0.5)
    alive = [c for c in children if os.path.exists(f"/proc/{c}") and
             "zombie" not in open(f"/proc/{c}/status").read().lower()]
    assert not alive, alive


def test_ctrl_c_during_an_animation_leaves_no_gif(tmp_path):
    """The GIF's frames are being drawn: Ctrl-C stops at once, with no partial file."""
    gif = tmp_path / "crossing.gif"
    p = _start("animate", str(ROOT / "configs" / "cedra.yaml"), "--out", str(gif))
    time.sleep(6.0)  # the route is assembled and frames are being drawn (it takes ~15 s)
    assert p.poll() is None
    secs, code, err = _interrupt(p)
    assert code == 130 and secs < 3.0, (code, secs, err[-500:])
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
