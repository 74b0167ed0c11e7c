"""Parameter drawings: written for every rover, and their dimension legs are the geometry."""

import numpy as np
import pytest

from rover_opt import load_rover, rover_from_dict
from rover_opt.plots.dimensions import dimension_legs, rest_pose
from rover_opt.plots.drawing import parameter_figure
from tests.common import CEDRA, ROOT, cart_dict

ROVERS = {"cedra": lambda: load_rover(CEDRA),
          "rocker_bogie": lambda: load_rover(ROOT / "configs" / "rocker_bogie.yaml"),
          "cart": lambda: rover_from_dict(cart_dict())}


@pytest.fixture(params=list(ROVERS), scope="module")
def posed(request):
    rover = ROVERS[request.param]()
    kin, c, theta = rest_pose(rover)
    return rover, kin, c, theta


@pytest.mark.parametrize("name", list(ROVERS))
def test_figure_is_written_for_every_rover(tmp_path, name):
    out = tmp_path / f"{name}.png"
    parameter_figure(ROVERS[name](), out)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_rest_pose_is_closed_on_flat_ground_with_the_rear_wheel_at_zero(posed):
    rover, kin, c, theta = posed
    nw = len(rover.wheels)
    assert c[:nw].min() == pytest.approx(0.0, abs=1e-12)
    P = kin.positions(c, theta)
    r = rover.parameters[rover.wheel_radius]
    for j, w in enumerate(rover.wheels):  # every centre a radius above its contact (x_j, 0)
        assert np.allclose(P[w.centre], [c[j], r], rtol=0, atol=1e-12), w.name
    for a, b in rover.loops.values():
        assert np.allclose(P[a], P[b], rtol=0, atol=1e-12)


def test_legs_sum_to_the_assembled_points(posed):
    """base + x-leg + y-leg = the point that Newton assembly put there, for every offset
    point; consecutive legs of a point join up; x-legs run along the frame's x-axis."""
    rover, kin, c, theta = posed
    P = kin.positions(c, theta)
    legs = dimension_legs(rover, kin, c, theta)
    by_point: dict[str, list] = {}
    for lg in legs:
        by_point.setdefault(lg.point, []).append(lg)
    offset_points = [n for n, d in rover.points.items() if not d.mid]
    assert set(by_point) <= set(offset_points)
    angles = {a: c[len(rover.wheels) + i] for i, a in enumerate(rover.angles)}
    for name in offset_points:
        d = rover.points[name]
        pl = by_point.get(name, [])
        total = P[d.base] + sum((lg.end - lg.start for lg in pl), np.zeros(2))
        assert np.allclose(total, P[name], rtol=0, atol=1e-12), name
        if pl:
            assert np.allclose(pl[0].start, P[d.base], atol=1e-15)
            assert np.allclose(pl[-1].end, P[name], atol=1e-12)
        for a, b in zip(pl[:-1], pl[1:], strict=False):
            assert np.array_equal(a.end, b.start)
        for lg in pl:
            th = angles[lg.frame] if lg.frame else 0.0
            axis = np.array([np.cos(th), np.sin(th)]) if lg.axis == "x" \
                else np.array([-np.sin(th), np.cos(th)])
            assert np.allclose(lg.end - lg.start, lg.value * axis, atol=1e-15)


def test_cedra_legs_carry_the_design_values():
    rover = load_rover(CEDRA)
    kin, c, theta = rest_pose(rover)
    legs = {(lg.point, lg.label): lg for lg in dimension_legs(rover, kin, c, theta)}
    # Every one of l1..l15 labels at least one leg.
    labels = {lg.label.lstrip("-") for lg in legs.values()}
    assert {f"l{i}" for i in range(1, 16)} <= labels
    # ψ = 0 at rest: the body frame is the world frame moved to W1 = (0, 0.10).
    lg = legs[("P_m", "l2")]
    assert np.allclose(lg.start, [0.0, 0.10], atol=1e-12)
    assert np.allclose(lg.end - lg.start, [0.35, 0.0], atol=1e-12)
    assert legs[("W2", "-l1")].value == pytest.approx(-0.15)
    assert np.allclose(legs[("S_b", "l14")].end, [0.50, 0.40], atol=1e-12)
    # P_m's y-offset is the number 0: no leg. W2's is -l15 = 0: a labelled zero-length leg.
    assert not any(p == "P_m" and lg.axis == "y" for (p, _), lg in legs.items())
    assert legs[("W2", "-l15")].length == 0.0 and legs[("W3", "-l15")].length == 0.0
    # The four-bar's legs: l5 along α from P_a; l8 then l11 along β from A reach W4.
    P = kin.positions(c, theta)
    assert legs[("A", "l5")].length == pytest.approx(0.2102, abs=1e-12)
    assert np.allclose(legs[("W4", "l11")].end, P["W4"], atol=1e-12)
    assert {n for n, d in rover.points.items() if d.mid} == {"C_fork"}
