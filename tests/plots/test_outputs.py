"""Output a person reads at a glance: a study's rovers.png draws both designs at the same
positions in panels of their own with labelled axes; animations are 1280 px wide, draw the
spring, and for a study run show the initial and the optimized design at the same instant."""

import numpy as np
import pytest
from PIL import Image

from rover_opt.export.animate import GIF_WIDTH_PX, _springs, animate_study
from rover_opt.plots.scene import _snapshot_states, snapshot_figure


@pytest.fixture(scope="module")
def two_designs(bump_model):
    th0 = bump_model.theta0
    th1 = th0.copy()
    names = list(bump_model.rover.parameter_names)
    th1[names.index("l2")] *= 1.2  # a longer front link: another design on the same route
    out = []
    for th in (th0, th1):
        xs = np.linspace(*bump_model.kin.route(th), 200)
        out.append((th, bump_model.kin.march(xs, th)))
    return out


def test_snapshots_pair_states_at_the_same_reference_position(bump_model, two_designs):
    (_, C0), (_, C1) = two_designs
    ref = bump_model.rover.ref_index
    pairs = _snapshot_states(bump_model, C0, C1, 6)
    spacing = max(np.diff(C0[:, ref]).max(), np.diff(C1[:, ref]).max())
    assert len(pairs) == 6
    for i, j in pairs:
        assert abs(C0[i, ref] - C1[j, ref]) <= spacing
    assert C1[pairs[0][1], ref] < C1[pairs[-1][1], ref]


def test_rovers_figure_has_a_labelled_panel_per_position_holding_both_designs(bump_model,
                                                                             two_designs):
    import matplotlib.pyplot as plt

    fig = snapshot_figure(bump_model, *two_designs, "test")
    try:
        axes = [a for a in fig.axes if a.get_visible()]
        assert len(axes) == 6
        pairs = _snapshot_states(bump_model, two_designs[0][1], two_designs[1][1], 6)
        for ax, (i, j) in zip(axes, pairs, strict=True):
            assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
            x0, x1 = ax.get_xlim()
            y0, y1 = ax.get_ylim()
            # Every point of both designs inside its panel: nothing clipped, nothing shared.
            for (th, C), k in zip(two_designs, (i, j), strict=True):
                P = np.array(list(bump_model.kin.positions(C[k], th).values()))
                assert (P[:, 0] > x0).all() and (P[:, 0] < x1).all()
                assert (P[:, 1] > y0).all() and (P[:, 1] < y1).all()
    finally:
        plt.close(fig)


def test_a_study_animation_is_wide_with_both_designs_and_the_spring(bump_model, tmp_path,
                                                                    two_designs):
    (th0, _), (th1, _) = two_designs
    assert len(_springs(bump_model.rover, list(bump_model.kin.point_names))) == 1
    out = tmp_path / "study.gif"
    n = animate_study(bump_model, bump_model, out, th0, th1, fps=0.5)
    im = Image.open(out)
    assert im.size[0] == GIF_WIDTH_PX >= 1280 and im.n_frames == n >= 2
    # Two panels, one above the other: the image is taller than one panel's aspect gives.
    assert im.size[1] > 0.35 * im.size[0]


def test_animate_names_a_study_file_that_is_not_one(tmp_path, capsys):
    """A hostile trial: a garbage study.yaml in a run folder was blamed on --terrain (or,
    with --terrain, taken silently)."""
    from rover_opt.cli import main
    from tests.common import ROOT

    run = tmp_path / "run"
    run.mkdir()
    (run / "design.yaml").write_text((ROOT / "configs" / "cedra.yaml").read_text())
    (run / "study.yaml").write_text("- 1\n")
    for extra in ([], ["--terrain", str(ROOT / "configs" / "flat.yaml")]):
        assert main(["animate", str(run), "--out", str(tmp_path / "a.gif"), *extra]) == 2
        err = capsys.readouterr().err
        assert "study.yaml: <top>: not the study a run wrote" in err
    (run / "study.yaml").write_text(f"rover: {ROOT / 'configs' / 'cedra.yaml'}\n"
                                    "ground_class: {class: B}\n")
    assert main(["animate", str(run), "--out", str(tmp_path / "a.gif")]) == 2
    assert "seeded profiles of a class of ground" in capsys.readouterr().err
    assert not (tmp_path / "a.gif").exists()
