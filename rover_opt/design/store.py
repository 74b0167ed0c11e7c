"""A sweep's results store: one SQLite row per finished point, written as it finishes (a
crash or Ctrl-C loses only the points in flight), keyed by a hash of what the points depend
on, so that a store is resumed only by the sweep that wrote it."""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import time
from pathlib import Path

import casadi
import numpy as np
import pandas as pd

from rover_opt.core.errors import ConfigError
from rover_opt.core.runs import umask
from rover_opt.core.util import raise_if_interrupted
from rover_opt.core.version import __version__


class Store:
    """SQLite store of a sweep: one row per finished point, written as it finishes.

    Parameters
    ----------
    path : Path
        The database file.
    study_hash : str
        Hash of the resolved study and sweep settings; a store written by another study is
        refused (and left unchanged).
    """

    def __init__(self, path: Path, study_hash: str, meta: dict):
        self.path = path
        new = not path.exists()
        path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(path)
        with self.db:
            self.db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            self.db.execute(
                "CREATE TABLE IF NOT EXISTS points (idx INTEGER PRIMARY KEY, kind TEXT, "
                "eps REAL, status TEXT, solver_status TEXT, success INTEGER, nlp_a REAL, "
                "nlp_b REAL, metrics TEXT, violations TEXT, design TEXT, stats TEXT, "
                "study_hash TEXT, versions TEXT, x BLOB, finished REAL)")
        if new:  # sqlite creates its file 0644 whatever the umask
            os.chmod(path, 0o666 & ~umask())
        row = self.db.execute("SELECT value FROM meta WHERE key='study_hash'").fetchone()
        if row is None:
            if not new and self.db.execute("SELECT COUNT(*) FROM points").fetchone()[0]:
                raise ConfigError(str(path), "study_hash", "store has points but no study hash")
            with self.db:
                self.db.executemany("INSERT INTO meta VALUES (?, ?)",
                                    [("study_hash", study_hash)]
                                    + [(k, json.dumps(v)) for k, v in meta.items()])
        elif row[0] != study_hash:
            self.db.close()
            raise ConfigError(str(path), "study_hash", f"store was written by a different study "
                              f"or sweep ({row[0][:12]} ≠ {study_hash[:12]}); use another --out "
                              "or --force")
        self.study_hash = study_hash

    def meta(self) -> dict:
        """The settings the store was created with."""
        rows = self.db.execute("SELECT key, value FROM meta WHERE key != 'study_hash'")
        return {k: json.loads(v) for k, v in rows.fetchall()}

    def finished(self) -> dict[int, dict]:
        cur = self.db.execute("SELECT idx, kind, eps, status, success, nlp_a, nlp_b, x FROM points")
        out = {}
        for idx, kind, eps, status, success, a, b, x in cur.fetchall():
            out[idx] = {"index": idx, "kind": kind, "eps": eps, "status": status,
                        "success": bool(success), "nlp_a": a, "nlp_b": b,
                        "x": np.frombuffer(x, dtype=float) if x is not None else None}
        return out

    def put(self, r: dict) -> None:
        raise_if_interrupted()  # a result that finished as Ctrl-C came is not kept
        versions = {"rover_opt": __version__, "casadi": casadi.__version__,
                    "numpy": np.__version__}
        with self.db:  # one transaction per point: a crash loses only points in flight
            self.db.execute(
                "INSERT OR REPLACE INTO points VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (r["index"], r["kind"], r["eps"], r["status"], r["solver_status"],
                 int(r["success"]), r["nlp_a"], r["nlp_b"], json.dumps(r["metrics"]),
                 json.dumps(r["violations"]), json.dumps(r["design"]),
                 json.dumps(r["stats"], default=str), self.study_hash, json.dumps(versions),
                 None if r["x"] is None else np.asarray(r["x"], float).tobytes(), time.time()))

    def dataframe(self) -> pd.DataFrame:
        """One row per point: status, ε, NLP objectives, verified metrics, design values."""
        df = pd.read_sql_query("SELECT idx, kind, eps, status, solver_status, success, nlp_a, "
                               "nlp_b, metrics, design, stats FROM points ORDER BY idx", self.db)
        if df.empty:
            return df
        met = pd.DataFrame([json.loads(v) for v in df.pop("metrics")])
        des = pd.DataFrame([json.loads(v) for v in df.pop("design")]).add_prefix("design_")
        stats = pd.DataFrame([json.loads(v) for v in df.pop("stats")])
        df["solve_seconds"] = stats.get("solve_seconds")
        return pd.concat([df, met, des], axis=1)

    def close(self) -> None:
        self.db.close()


def sweep_hash(fingerprint: str, a: str, b: str, points: int, quick: bool) -> str:
    """What a store's points depend on: the study's content, the sweep's settings and the
    solver's version. (Not the worker count: it only picks which finished point warm-starts
    which, and a resumed sweep with another count agrees to the solver's tolerance.)"""
    blob = json.dumps({"study": fingerprint, "a": a, "b": b, "points": points,
                       "quick": quick, "version": __version__, "casadi": casadi.__version__},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()
