import os
import tempfile

import pytest

# Nothing a test runs may write into the home folder (rerun, matplotlib and friends).
_HOME = tempfile.mkdtemp(prefix="nrns-tests-home-")
os.environ.setdefault("XDG_CONFIG_HOME", os.path.join(_HOME, "config"))
os.environ.setdefault("XDG_DATA_HOME", os.path.join(_HOME, "data"))
os.environ.setdefault("XDG_CACHE_HOME", os.path.join(_HOME, "cache"))

from nrns.sim.config import BuildingConfig, WorldConfig  # noqa: E402


@pytest.fixture(scope="session")
def apartment_config() -> WorldConfig:
    return WorldConfig()


@pytest.fixture(scope="session")
def home_config() -> WorldConfig:
    return WorldConfig(building=BuildingConfig(family="home"))


@pytest.fixture(scope="session")
def apartment_sim(apartment_config):
    from nrns.sim.embedded.world import EmbeddedSimulator

    sim = EmbeddedSimulator(apartment_config)
    yield sim
    sim.close()
