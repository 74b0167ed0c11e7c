import numpy as np
import pytest

from rover_opt import AssemblyError, RoverModel
from rover_opt.ground.terrain import FLAT
from tests.common import assemble_at

DESIGN_POSE = {"W1": (0, .10), "P_m": (.35, .10), "W2": (.20, .10), "W3": (.50, .10),
               "P_a": (.45, .25), "P_b": (.50, .12), "A": (.66, .26), "B": (.68, .13),
               "W4": (.75, .10)}


def test_flat_ground_pose_matches_design(flat_model):
    m = flat_model
    c = m.kin.assemble(0.2, m.theta0)
    P = m.kin.positions(c, m.theta0)
    for name, xy in DESIGN_POSE.items():
        assert np.allclose(P[name], xy, atol=1.5e-3), name
    assert c[m.nw] == pytest.approx(0.0, abs=1e-12)  # psi


def _circle_intersections(p0, r0, p1, r1):
    d = np.linalg.norm(p1 - p0)
    a = (r0**2 - r1**2 + d**2) / (2 * d)
    h = np.sqrt(r0**2 - a**2)
    e = (p1 - p0) / d
    mid = p0 + a * e
    perp = np.array([-e[1], e[0]])
    return mid + h * perp, mid - h * perp


@pytest.mark.parametrize("x2", [-0.6, -0.25, 0.0, 0.15, 0.4])
def test_four_bar_angles_agree_with_closed_form(bump_model, x2):
    """Given the input rocker angle α, β and γ follow from intersecting two circles."""
    m = bump_model
    th = m.theta0
    c = assemble_at(m, x2)
    P = m.kin.positions(c, th)
    l9, l10 = m.param("l9"), m.param("l10")
    cands = _circle_intersections(P["A"], l10, P["P_b"], l9)
    # The reference branch: B below the line from A to P_b (as in the rest pose).
    B = min(cands, key=lambda b: np.linalg.norm(b - P["B"]))
    beta = np.arctan2(*(B - P["A"])[::-1])
    gamma = np.arctan2(*(B - P["P_b"])[::-1])
    i = m.nw + list(m.rover.angles).index("beta")
    assert c[i] == pytest.approx(beta, abs=1e-9)
    assert c[i + 1] == pytest.approx(gamma, abs=1e-9)
    other = max(cands, key=lambda b: np.linalg.norm(b - P["B"]))
    assert np.linalg.norm(other - B) > 0.05  # the branches are well apart


def test_route_stays_on_the_reference_branch(bump_model, bump_route):
    """The four-bar keeps the rest pose's orientation all along the route (no branch jump)."""
    m = bump_model
    P = np.asarray(m.kin.points_fun.map(len(bump_route.C))(bump_route.C.T, m.theta0))
    names = m.kin.point_names
    A, B, Pb = (P[:, names.index(n)::len(names)] for n in ("A", "B", "P_b"))
    cross = (Pb[0] - A[0]) * (B[1] - A[1]) - (Pb[1] - A[1]) * (B[0] - A[0])
    assert np.all(np.sign(cross) == np.sign(cross[0]))
    assert np.abs(cross).min() > 1e-3
    assert np.abs(np.diff(bump_route.C[:, m.nw:], axis=0)).max() < 0.2  # rad per 5 mm


def test_unassemblable_linkage_names_loop_and_x2(cedra):
    bad = cedra.with_parameters(l9=0.02)
    m = RoverModel(bad, FLAT)
    with pytest.raises(AssemblyError, match=r"cedra\.yaml: .* at x_w2 = 0\.2000 m: loop .four_bar"):
        m.kin.assemble(0.2, m.theta0)
