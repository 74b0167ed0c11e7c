import os

os.environ.setdefault("MPLBACKEND", "Agg")

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from rover_opt import RoverModel, load_rover, load_terrain, rover_from_dict  # noqa: E402
from rover_opt.ground.terrain import FLAT  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CEDRA = ROOT / "configs" / "cedra.yaml"
BUMP = ROOT / "configs" / "bump.yaml"


@pytest.fixture(scope="session")
def cedra():
    return load_rover(CEDRA)


@pytest.fixture(scope="session")
def bump_model(cedra):
    return RoverModel(cedra, load_terrain(BUMP))


@pytest.fixture(scope="session")
def flat_model(cedra):
    return RoverModel(cedra, FLAT)


@pytest.fixture(scope="session")
def bump_route(bump_model):
    """Coordinates marched over the bump at 5 mm steps."""
    from rover_opt.analysis.simulate import build_route
    return build_route(bump_model, step=5e-3)


def cart_dict() -> dict:
    """A rigid two-wheel cart: the second description the machinery must handle."""
    return {
        "name": "cart",
        "parameters": {"L": 0.6, "a": 0.25, "h": 0.15, "r": 0.08, "m_body": 12.0,
                       "I_body": 0.4, "m_wheel": 1.0, "I_wheel": 0.01},
        "positive": ["L", "r", "m_body", "I_body", "m_wheel", "I_wheel"],
        "angles": {"psi": 0.0},
        "root": "rear", "reference_wheel": "front",
        "wheel": {"radius": "r", "mass": "m_wheel", "inertia": "I_wheel"},
        "wheels": [{"name": "rear", "centre": "R", "carrier": "psi", "x_guess": 0.0},
                   {"name": "front", "centre": "F", "carrier": "psi", "x_guess": 0.6}],
        "points": {"F": ["R", "psi", ["L", 0]], "C": ["R", "psi", ["a", "h"]]},
        "bodies": {"body": {"angle": "psi", "mass": "m_body", "inertia": "I_body", "com": "C"}},
        "motors": {"stall_torque": 6.0, "no_load_speed": 6.0, "loss_coefficient": 0.11},
        "ground": {"mu": 0.6},
        "drive": {"speed": 0.2, "top_speed": 0.5},
        "links": [["R", "F"], ["R", "C", "F"]],
    }


@pytest.fixture(scope="session")
def energy_peak_front(tmp_path_factory):
    """The quick three-point energy / peak-torque front of the shipped energy study, solved once
    for every test that compares a sweep against an uninterrupted one."""
    from rover_opt.design.sweep import run_pareto
    out = tmp_path_factory.mktemp("sweep") / "clean"
    return run_pareto(ROOT / "studies" / "cedra_energy.yaml", ("energy", "peak_torque"), 3,
                      out=out, quick=True, progress=False)


@pytest.fixture(scope="session")
def rocker_bogie_model():
    return RoverModel(load_rover(ROOT / "configs" / "rocker_bogie.yaml"), load_terrain(BUMP))


@pytest.fixture(scope="session")
def six_wheeler_model():
    """The baseline of the topology comparison: a description only, no code of its own."""
    return RoverModel(load_rover(ROOT / "configs" / "six_wheeler.yaml"), load_terrain(BUMP))


@pytest.fixture(scope="session")
def cart_model():
    return RoverModel(rover_from_dict(cart_dict()), load_terrain(BUMP))


def assemble_at(model, x2, step=2e-3):
    lo, _ = model.kin.route(model.theta0)
    xs = np.linspace(lo, x2, max(2, int((x2 - lo) / step) + 1))
    return model.kin.march(xs, model.theta0)[-1]
