import os

os.environ.setdefault("MPLBACKEND", "Agg")
# No background compiles of the kernels of each test's ground (two workers' CPU is for the
# tests; a cached kernel is still loaded): tests/core/test_compiled.py turns them on.
os.environ.setdefault("ROVER_OPT_BACKGROUND", "0")


import pytest  # noqa: E402

from rover_opt import RoverModel, load_rover, load_terrain, rover_from_dict  # noqa: E402
from tests.common import BUMP, CEDRA, ROOT, cart_dict  # noqa: E402


@pytest.fixture(scope="session")
def cedra():
    return load_rover(CEDRA)


@pytest.fixture(scope="session")
def bump_model(cedra):
    return RoverModel(cedra, load_terrain(BUMP))


@pytest.fixture(scope="session")
def bump_route(bump_model):
    """Coordinates marched over the bump at 5 mm steps."""
    from rover_opt.analysis.simulate import build_route
    return build_route(bump_model, step=5e-3)


@pytest.fixture(scope="session")
def energy_peak_front(tmp_path_factory):
    """The quick three-point energy / peak-torque front of the shipped energy study, solved once
    for every test that compares a sweep against an uninterrupted one."""
    from rover_opt.design.sweep import run_pareto
    out = tmp_path_factory.mktemp("sweep") / "clean"
    return run_pareto(ROOT / "studies" / "cedra_energy.yaml", ("energy", "peak_torque"), 3,
                      out=out, quick=True, progress=False)


@pytest.fixture(scope="session")
def six_wheeler_model():
    """The baseline of the topology comparison: a description only, no code of its own."""
    return RoverModel(load_rover(ROOT / "configs" / "six_wheeler.yaml"), load_terrain(BUMP))


@pytest.fixture(scope="session")
def cart_model():
    return RoverModel(rover_from_dict(cart_dict()), load_terrain(BUMP))
