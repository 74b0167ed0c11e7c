import casadi as ca
import numpy as np
import pytest

from rover_opt.ground.terrain import Bump, Terrain, reference_bump


def test_bump_profile_and_exact_derivatives():
    T = Terrain((Bump(0.225, 0.225, 0.0), Bump(0.1, 0.3, 1.0)))
    f = T.profile_function()
    for x in (-0.3, 0.05, 0.8, 1.2):
        y, dy, ddy = (float(v) for v in f(x))
        h = 1e-5
        yp, ym = float(f(x + h)[0]), float(f(x - h)[0])
        assert y == pytest.approx(0.225 * np.exp(-(x / 0.225) ** 2)
                                  + 0.1 * np.exp(-((x - 1) / 0.3) ** 2), rel=1e-12)
        assert dy == pytest.approx((yp - ym) / (2 * h), rel=1e-6, abs=1e-9)
        assert ddy == pytest.approx((yp - 2 * y + ym) / h**2, rel=1e-4, abs=1e-5)


def test_offset_path_is_at_distance_r_along_the_normal():
    T = reference_bump()
    x = ca.SX.sym("x")
    O, et, n = T.offset_path(x, 0.1)
    g, _, _ = T.frame(x)
    fn = ca.Function("f", [x], [O, et, n, g, ca.jacobian(O, x)])
    for xv in (-0.2, 0.0, 0.13, 0.4):
        O_, et_, n_, g_, dO = (np.asarray(v).ravel() for v in fn(xv))
        assert np.linalg.norm(O_ - g_) == pytest.approx(0.1, rel=1e-12)
        assert np.dot(et_, n_) == pytest.approx(0.0, abs=1e-14)
        # The centre path is parallel to the ground where the offset is valid.
        assert abs(np.dot(dO, n_)) < 1e-12


def test_reference_bump_is_followable_but_a_sharp_dip_is_not():
    assert reference_bump().unfollowable_ranges(0.1) == []
    dip = Terrain((Bump(-0.1, 0.1, 0.5),))
    # Closed form at the bottom: y'' = 2h/w² → concave radius w²/(2|h|) = 0.05 m < r.
    assert dip.min_concave_radius() == pytest.approx(0.05, rel=1e-3)
    bad = dip.unfollowable_ranges(0.1)
    assert len(bad) == 1 and bad[0][0] < 0.5 < bad[0][1]
    assert dip.unfollowable_ranges(0.04) == []
