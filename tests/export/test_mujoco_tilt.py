"""The side-slope tip-over angle (docs/model.md §19) against MuJoCo: the exported rover on a
plane whose gravity turns sideways stands 1° below the model's angle and tips 1° above it,
with its suspension free (the statics of §19.1) and locked (the support polygon)."""

import pytest

from rover_opt import load_rover
from rover_opt.analysis.stability import flat_pose, flat_support, pose_angles
from rover_opt.rover.stability import side_slope_free
from tests.common import ROOT

pytest.importorskip("mujoco")

from rover_opt.export.mujoco_tilt import tilt_model, tipped  # noqa: E402


@pytest.mark.parametrize("name", ["cedra", "rocker_bogie", "six_wheeler"])
def test_mujoco_tips_within_a_degree_of_the_model(name):
    rover = load_rover(ROOT / "configs" / f"{name}.yaml")
    model, ex = tilt_model(rover)
    fm, c = flat_pose(rover)
    free = side_slope_free(fm, c)["right_deg"]
    _, s = flat_support(rover)
    locked = pose_angles(s)["right_deg"]
    assert free < locked - 4  # a wheel of a pair lifts well before the polygon tips
    for angle, lock in ((free, False), (locked, True)):
        assert not tipped(model, ex, angle - 1.0, lock)
        assert tipped(model, ex, angle + 1.0, lock)
