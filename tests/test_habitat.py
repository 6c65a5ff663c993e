"""The Habitat backend: its configs through every stage's parser, its scene lists, and the
backend conformance suite (`nrns sim check`) on the embedded world here and on habitat-sim
where it imports (it does not on the machine this project is built on)."""

import importlib.util
import os
from pathlib import Path

import pytest

from nrns.cli import main as cli
from nrns.config import parse_command
from nrns.errors import ConfigError
from nrns.sim.conformance import CHECKS, run_conformance
from nrns.sim.embedded.world import EmbeddedSimulator
from nrns.sim.habitat.scenes import scene_lists

HABITAT = importlib.util.find_spec("habitat_sim") is not None
SKIP_HABITAT = (
    "habitat-sim is not installed here; on a machine with it: nrns sim check --config conf/sim/habitat_gibson.yaml"
)


def test_every_stage_takes_the_habitat_configs():
    import importlib

    from nrns.cli import _commands

    functions = {
        name: getattr(importlib.import_module(module), f)
        for name, target in _commands()
        if target
        for module, f in [target]
    }
    stages = {
        "nrns data videos": ["--config", "conf/data/apartment_videos.yaml"],
        "nrns eval episodes": ["--config", "conf/eval/apartment_episodes.yaml"],
        "nrns eval run": ["--config", "conf/eval/oracle.yaml"],
        "nrns sweep": ["--config", "conf/sweep/ablation.yaml"],
        "nrns sim check": [],
    }
    for prog, argv in stages.items():
        parsed = parse_command(prog, functions[prog], [*argv, "--config", "conf/sim/habitat_gibson.yaml"])
        assert parsed.kwargs["world"].habitat.scene_path == "gibson/{scene}.glb", prog
    parsed = parse_command("nrns sim check", functions["nrns sim check"], ["--config", "conf/sim/habitat_mp3d.yaml"])
    assert parsed.kwargs["world"].habitat.scenes == "nrns:mp3d"


def test_scene_lists_of_nrns_and_of_a_users_file(tmp_path):
    gibson, mp3d = scene_lists("nrns:gibson"), scene_lists("nrns:mp3d")
    assert [len(gibson[s]) for s in ("train", "val", "test")] == [72, 14, 14] and "Cantwell" in gibson["test"]
    assert [len(mp3d[s]) for s in ("train", "val", "test")] == [61, 11, 18] and not set(mp3d["train"]) & set(
        mp3d["test"]
    )
    (tmp_path / "mine.yaml").write_text("train: [a, b]\nval: [c]\ntest: [d]\n")
    assert scene_lists(str(tmp_path / "mine.yaml"))["val"] == ["c"]
    (tmp_path / "bad.yaml").write_text("train: [a]\nval: c\ntest: [d]\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: field val must be a list of scene ids"):
        scene_lists(str(tmp_path / "bad.yaml"))
    with pytest.raises(ConfigError, match=r"no NRNS scene list 'hm3d'"):
        scene_lists("nrns:hm3d")


@pytest.mark.skipif(HABITAT, reason="habitat-sim is installed: the backend runs")
def test_without_habitat_sim_the_backend_says_how_to_install_it():
    from nrns.sim import make_simulator
    from nrns.sim.config import HabitatConfig, WorldConfig

    with pytest.raises(ConfigError, match=r"world.habitat needs habitat-sim.*conda install habitat-sim"):
        make_simulator(WorldConfig(habitat=HabitatConfig()))


def test_conformance_on_the_embedded_world(capsys):
    assert cli(["sim", "check", "--config", "conf/sim/apartment.yaml", "--scene", "apartment_00900"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("PASS") == len(CHECKS) and f"{len(CHECKS)} of {len(CHECKS)} checks passed" in printed


class HiddenCollisions(EmbeddedSimulator):
    """A backend that never reports a collision."""

    def step(self, action):
        observation = super().step(action)
        return type(observation)(observation.rgb, observation.depth, observation.odometry, False)


def test_conformance_fails_a_backend_that_hides_collisions():
    from nrns.sim.config import WorldConfig

    (wall,) = run_conformance(HiddenCollisions, WorldConfig(), "apartment_00900", checks=["wall collision"])
    assert not wall.passed and "without a collision" in wall.detail


@pytest.mark.skipif(not HABITAT, reason=SKIP_HABITAT)
def test_conformance_on_habitat():
    scene = os.environ.get("NRNS_HABITAT_SCENE", "Cantwell")
    root = Path(os.environ.get("NRNS_SCENE_ROOT", "data/scene_datasets"))
    if not (root / "gibson" / f"{scene}.glb").is_file():
        pytest.skip(f"no Gibson scene {root}/gibson/{scene}.glb (set NRNS_SCENE_ROOT and NRNS_HABITAT_SCENE)")
    argv = ["sim", "check", "--config", "conf/sim/habitat_gibson.yaml", "--scene", scene]
    assert cli([*argv, f"--world.habitat.scene_root={root}"]) == 0
