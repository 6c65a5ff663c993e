import atexit
import os
import shutil
import tempfile

import pytest

# Nothing a test runs may write into the home folder (rerun, matplotlib and friends).
_HOME = tempfile.mkdtemp(prefix="nrns-tests-home-")
atexit.register(shutil.rmtree, _HOME, ignore_errors=True)
os.environ.setdefault("XDG_CONFIG_HOME", os.path.join(_HOME, "config"))
os.environ.setdefault("XDG_DATA_HOME", os.path.join(_HOME, "data"))
os.environ.setdefault("XDG_CACHE_HOME", os.path.join(_HOME, "cache"))
# Commands track into MLflow by default: into a store of the test session, not runs/.
os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{os.path.join(_HOME, 'mlflow.db')}"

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


@pytest.fixture(scope="session")
def tiny_graphs(tmp_path_factory):
    """Graph folders of two tiny generated datasets: training scenes and held-out scenes."""
    from nrns.data.graphs import GraphConfig, build_graphs
    from nrns.data.videos import VideoGenerationConfig, generate_videos
    from nrns.models.encoder_config import EncoderConfig
    from nrns.sim.config import CameraConfig

    world = WorldConfig(camera=CameraConfig(height=60, width=80))
    encoder = EncoderConfig(input_height=48, input_width=64)
    folders = {}
    for split in ("train", "val"):
        root = tmp_path_factory.mktemp(f"videos_{split}")
        generate_videos(
            world,
            VideoGenerationConfig(split=split, scenes=2, videos_per_scene=3, points=(3, 4)),
            root,
            workers=1,
            progress=False,
        )
        folders[split] = build_graphs(root, encoder, GraphConfig(), progress=False)
    return folders
