"""Compare designs optimized for different objectives on every metric (issue: how good is a
straight-CG design when judged dynamically?)."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .errors import ConfigError
from .study import run_study
from .util import atomic_write, ensure_new
from .validate import keys, mapping, read_yaml
from .verify import METRIC_NAMES


@dataclass
class CompareResult:
    table: pd.DataFrame
    folder: Path
    success: bool
    statuses: dict[str, str]


def run_compare(spec: str | Path, out: str | Path | None = None, force: bool = False,
                quick: bool = False, progress: bool = True) -> CompareResult:
    """Run every study a compare file lists and tabulate the re-run metrics side by side.

    The compare file has ``name`` and ``studies`` (paths relative to it). Each study writes its
    own run folder inside the compare folder; the table has the initial design first.
    """
    from .report import compare_figure

    spec = Path(spec)
    src = str(spec)
    d = mapping(src, "<top>", read_yaml(spec))
    keys(src, "", d, {"name", "description", "studies"}, ("studies",))
    studies = d["studies"]
    if not isinstance(studies, list) or len(studies) < 2:
        raise ConfigError(src, "studies", "must list at least two study files")
    paths = [(spec.parent / p).resolve() for p in studies]
    for i, p in enumerate(paths):
        if not p.exists():
            raise ConfigError(src, f"studies[{i}]", f"file not found: {p}")
    name = str(d.get("name", spec.stem))
    folder = Path(out) if out else Path("runs") / name
    ensure_new(folder, force)
    if folder.exists():
        shutil.rmtree(folder)
    rows, statuses = [], {}
    for p in paths:
        res = run_study(p, out=folder / p.stem, force=True, quick=quick, progress=progress)
        if not rows:
            rows.append({"design": "initial", **res.summary["initial"]})
        rows.append({"design": res.summary["study"], **res.summary["optimized"]})
        statuses[res.summary["study"]] = res.status
    table = pd.DataFrame(rows)[["design", *METRIC_NAMES]]
    atomic_write(folder / "compare.csv", table.to_csv(index=False))
    compare_figure(table, folder / "compare.png", f"{name}: every design on every metric "
                   "(simulator re-run; dotted: initial)")
    atomic_write(folder / "summary.json", json.dumps({"name": name, "statuses": statuses,
                                                      "table": rows}, indent=2, default=float))
    return CompareResult(table, folder, all(s == "optimal" for s in statuses.values()), statuses)
