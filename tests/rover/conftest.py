"""Fixtures only the rover tests use: CEDRA on flat ground, the rocker-bogie on the bump."""

import pytest

from rover_opt import RoverModel, load_rover, load_terrain
from rover_opt.ground.terrain import FLAT
from tests.common import BUMP, ROOT


@pytest.fixture(scope="session")
def flat_model(cedra):
    return RoverModel(cedra, FLAT)


@pytest.fixture(scope="session")
def rocker_bogie_model():
    return RoverModel(load_rover(ROOT / "configs" / "rocker_bogie.yaml"), load_terrain(BUMP))
