"""Compare designs optimized for different objectives on every metric: how good is a
straight-CG design (the authors' earlier kinematic criterion) when judged dynamically?"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .errors import ConfigError
from .runs import RunOwner, atomic_write, staged_folder
from .study import load_study, run_study
from .validate import keys, label, mapping, read_yaml
from .verify import METRIC_NAMES

log = logging.getLogger("rover_opt")


@dataclass
class CompareResult:
    """The metrics table (initial design first, then one row per study), the run folder,
    whether every study is optimal, and each study's status."""

    table: pd.DataFrame
    folder: Path
    success: bool
    statuses: dict[str, str]


def run_compare(spec: str | Path, out: str | Path | None = None, force: bool = False,
                quick: bool = False, progress: bool = True) -> CompareResult:
    """Run every study a compare file lists and tabulate the re-run metrics side by side.

    The compare file has ``name`` and ``studies`` (paths relative to it). The whole compare
    folder — compare.csv, compare.png, summary.json and one study folder per study — is
    staged and renamed into place only when every study has finished, so a failed or
    interrupted run leaves an older folder as it was.
    """
    from .report import compare_figure

    spec = Path(spec)
    src = str(spec)
    d = mapping(src, "<top>", read_yaml(spec))
    keys(src, "", d, {"name", "description", "studies"}, ("studies",))
    studies = d["studies"]
    if not isinstance(studies, list) or len(studies) < 2:
        raise ConfigError(src, "studies", "must list at least two study files")
    paths = []
    for i, p in enumerate(studies):
        if not isinstance(p, str) or not p.strip():
            raise ConfigError(src, f"studies[{i}]", f"must be the path of a study file, got {p!r}")
        try:
            path = (spec.parent / p).resolve()
        except (OSError, RuntimeError) as e:  # RuntimeError: a symlink loop (Python < 3.13)
            raise ConfigError(src, f"studies[{i}]", f"cannot be resolved ({e})") from None
        if not path.is_file():
            raise ConfigError(src, f"studies[{i}]", f"no such file: {path}")
        if path == spec.resolve():
            raise ConfigError(src, f"studies[{i}]", "is this compare file itself")
        paths.append(path)
    stems = [p.stem for p in paths]
    if len(set(stems)) != len(stems):
        raise ConfigError(src, "studies", "two studies share a file name; their run folders "
                          "would collide")
    name = label(src, "name", d.get("name", spec.stem))  # it names the run folder
    folder = Path(out) if out else Path("runs") / name
    owner = RunOwner("compare", name)
    for path in paths:  # every study is checked before the first one is solved
        load_study(path, quick)
    rows, statuses = [], {}
    with staged_folder(folder, owner, force) as tmp:
        for k, p in enumerate(paths, 1):
            log.info("[%s] study %d of %d: %s", name, k, len(paths), p.name)
            res = run_study(p, out=tmp / p.stem, quick=quick, progress=progress)
            if not rows:
                rows.append({"design": "initial", **res.summary["initial"]})
            rows.append({"design": res.summary["study"], **res.summary["optimized"]})
            statuses[res.summary["study"]] = res.status
        table = pd.DataFrame(rows)[["design", *METRIC_NAMES]]
        atomic_write(tmp / "compare.csv", table.to_csv(index=False))
        compare_figure(table, tmp / "compare.png", f"{name}: every design on every metric "
                       "(simulator re-run; dotted: initial)")
        atomic_write(tmp / "summary.json", json.dumps({"name": name, "statuses": statuses,
                                                       "table": rows}, indent=2, default=float))
    return CompareResult(table, folder, all(s == "optimal" for s in statuses.values()), statuses)
