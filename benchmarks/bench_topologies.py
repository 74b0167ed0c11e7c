"""Issue 10 target: the shipped topology comparison (three rovers, two objectives, six course
studies and nine designs scored, climbs included) finishes in ≤ 10 minutes on the 2-core
machine. Reports the wall time of each run and their median, per job kind from the run's own
summaries, and whether every study was optimal.

Run: ``python benchmarks/bench_topologies.py [--runs N] [--workers W] [--quick]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rover_opt.design.compare import run_compare  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "studies" / "compare_topologies.yaml"
TARGET_S = 600.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="the comparison's quick settings")
    a = ap.parse_args()
    print(machine())
    times = []
    for k in range(a.runs):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = run_compare(SPEC, out=Path(tmp) / "cmp", quick=a.quick, progress=False,
                              workers=a.workers)
            wall = time.perf_counter() - t0
            times.append(wall)
            per = {}
            for name in res.statuses:
                s = json.loads((res.folder / name / "summary.json").read_text())
                per[name] = (s["status"], s["iterations"], s["wall_seconds"])
        print(f"run {k + 1}: {wall:.1f} s wall with {a.workers} workers; every study optimal: "
              f"{res.success}")
        for name, (st, it, w) in per.items():
            print(f"  {name:<32} {st:<14} {it:>4} it. {w:7.1f} s")
    med = statistics.median(times)
    print(f"median {med:.1f} s over {len(times)} run(s) (target ≤ {TARGET_S:.0f} s): "
          f"{'met' if med <= TARGET_S else 'NOT met'}")
    return 0 if med <= TARGET_S else 1


if __name__ == "__main__":
    raise SystemExit(main())
