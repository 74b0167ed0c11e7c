"""Tip-over angles along a route, vectorized (rover.stability_route), against the per-state
support polygon and free-side-slope LP (rover.stability): every angle of every state of the
shipped rovers, and a route whose support polygon changes shape."""

import numpy as np
import pytest

from rover_opt import RoverModel, load_rover, load_terrain
from rover_opt.core.compiled import use_kernels
from rover_opt.rover.stability import _hull
from rover_opt.rover.stability_route import _hulls, route_tipover
from tests.common import BUMP, ROOT


@pytest.mark.parametrize("rover,lateral", [("cedra", 0.0), ("cedra", 0.03),
                                           ("rocker_bogie", 0.0), ("six_wheeler", -0.02)])
def test_route_angles_equal_the_per_state_ones(rover, lateral):
    """CEDRA's and the rocker-bogie's free side slope by the closed form (one direction of
    load shift), the six-wheeler's by its LP; the locked angles by the shared polygon."""
    m = RoverModel(load_rover(ROOT / "configs" / f"{rover}.yaml"), load_terrain(BUMP))
    xs = np.linspace(*m.kin.route(m.theta0), 120)
    C = m.kin.march(xs, m.theta0)
    new = route_tipover(m, C, m.theta0, lateral=lateral)
    with use_kernels(False):
        old = route_tipover(m, C, m.theta0, lateral=lateral)
    for k in old:
        # HiGHS's LP to its tolerance (the closed form is exact): 1e-6 deg.
        np.testing.assert_allclose(new[k], old[k], rtol=0, atol=1e-6, err_msg=k)
    assert 20 < new["side_slope"].min() < new["side_slope_locked"].min() + 30


def test_a_support_polygon_that_changes_along_the_route():
    """Four points, the third moving from outside the triangle of the others to inside: the
    states where the first state's hull no longer holds get their own."""
    base = np.array([[0.0, -1.0], [2.0, 0.0], [0.5, 0.0], [0.0, 1.0]])
    xz = np.repeat(base[None], 5, axis=0)
    xz[:, 2, 0] = [-0.5, -0.2, 0.2, 0.5, -0.8]   # behind the line x = 0: a corner
    groups = _hulls(xz, _hull(xz[0]))
    for hull, rows in groups:
        for i in rows:
            assert sorted(hull) == sorted(_hull(xz[i]))
    assert sorted(np.concatenate([r for _, r in groups]).tolist()) == list(range(5))
    assert len(groups) == 3  # states 0, 1, 4 share the first hull; 2 and 3 each their own
