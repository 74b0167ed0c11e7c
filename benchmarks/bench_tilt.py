"""Issue 24: the side-slope tip-over angle against MuJoCo.

Each shipped rover exported to MuJoCo (friction 2, so that it cannot slide below 63°) with
its root made free (the export moves it in the vertical plane only), standing braked on a
flat plane while gravity turns sideways over 1.5 s to α and holds for 1 s; it has tipped when
it rolls more than 5°. α is bisected to 0.25°, once with the suspension's joints free and once
locked (every hinge but the wheels' held at its start angle), beside the model's angles
(`rover-opt stability`): the free suspension's statics (until a wheel of a pair lifts) and the
support polygon's (locked).

Run: ``python benchmarks/bench_tilt.py``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import machine  # noqa: E402

from rover_opt import load_rover  # noqa: E402
from rover_opt.analysis.stability import flat_pose, flat_support, pose_angles  # noqa: E402
from rover_opt.export.mujoco_tilt import tilt_model, tip_angle  # noqa: E402
from rover_opt.rover.stability import side_slope_free  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
def main() -> None:
    print(f"machine: {machine()}")
    for name in ("cedra", "rocker_bogie", "six_wheeler"):
        t0 = time.perf_counter()
        rover = load_rover(ROOT / "configs" / f"{name}.yaml")
        model, ex = tilt_model(rover)
        _, s = flat_support(rover)
        poly = pose_angles(s)["right_deg"]
        fm, c = flat_pose(rover)
        model_free = side_slope_free(fm, c)["right_deg"]
        locked, free = tip_angle(model, ex, True), tip_angle(model, ex, False)
        print(f"{name:>13}: suspension free: model {model_free:.2f} deg, MuJoCo {free:.2f} deg "
              f"({free - model_free:+.2f}); locked: support polygon {poly:.2f} deg, MuJoCo "
              f"{locked:.2f} deg ({locked - poly:+.2f}); {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
