import json
import re
from pathlib import Path

import pytest

from nrns.cli import main
from nrns.config import ConfigError, parse_command
from nrns.eval.commands import run as eval_run
from nrns.sim.commands import preview
from nrns.sim.config import SplitConfig

CONF = Path(__file__).resolve().parent.parent / "conf" / "sim"


def parse(argv):
    return parse_command("nrns sim preview", preview, argv)


def test_config_file_and_dotted_overrides():
    parsed = parse(
        ["--config", str(CONF / "home.yaml"), "--world.camera.height=240", "--world.camera.width=320", "--seed=7"]
    )
    world = parsed.kwargs["world"]
    assert world.building.family == "home"
    assert (world.camera.height, world.camera.width) == (240, 320)
    assert parsed.kwargs["seed"] == 7
    assert "height: 240" in parsed.config_yaml


def test_overlay_config_turns_noise_on():
    parsed = parse(["--config", str(CONF / "apartment.yaml"), "--config", str(CONF / "noisy.yaml")])
    noise = parsed.kwargs["world"].noise
    assert noise.actuation and noise.sensor


def test_unknown_key_in_file_names_key_and_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("world:\n  camera:\n    heigth: 240\n")
    with pytest.raises(ConfigError) as error:
        parse(["--config", str(bad)])
    assert "heigth" in str(error.value) and str(bad) in str(error.value)


def test_unknown_override_is_rejected():
    with pytest.raises(ConfigError, match="world.camera.heigth"):
        parse(["--world.camera.heigth=3"])


def test_negative_resolution_names_the_key():
    with pytest.raises(ConfigError, match=r"world\.camera\.height"):
        parse(["--world.camera.height=-120"])


def test_missing_file_is_named():
    with pytest.raises(ConfigError, match="does-not-exist.yaml"):
        parse(["--config", "does-not-exist.yaml"])


def test_cross_field_checks_name_their_keys():
    with pytest.raises(ConfigError, match="splits.val"):
        parse(["--world.splits.val=[500, 900]"])
    with pytest.raises(ConfigError, match="building.min_rooms"):
        parse(["--world.building.min_rooms=9", "--world.building.max_rooms=4"])


def test_splits_are_disjoint_seed_ranges():
    splits = SplitConfig()
    train, val, test = (set(splits.seeds(s)) for s in ("train", "val", "test"))
    assert train and val and test
    assert not (train & val) and not (train & test) and not (val & test)
    with pytest.raises(ValueError, match="overlaps"):
        SplitConfig(train=(0, 10), val=(5, 20), test=(30, 40))


def test_cli_reports_bad_config_with_exit_code(capsys):
    assert main(["sim", "preview", "--world.camera.width=0"]) == 2
    assert "world.camera.width" in capsys.readouterr().err
    assert main(["sim", "nothing"]) == 2
    assert main(["--help"]) == 0


def test_cli_writes_run_info_and_preview(tmp_path):
    out = tmp_path / "preview"
    assert (
        main(
            ["sim", "preview", "--config", str(CONF / "apartment.yaml"), "--seed", "3", "--views", "2", f"--out={out}"]
        )
        == 0
    )
    for name in ("config.yaml", "run.json", "topdown.png", "views.png"):
        assert (out / name).stat().st_size > 0, name
    info = json.loads((out / "run.json").read_text())
    assert info["command"] == "nrns sim preview"
    assert info["packages"]["miniworld"] == "2.1.0"
    assert "commit" in info["git"]
    assert "family: apartment" in (out / "config.yaml").read_text()
    import cv2

    strip = cv2.imread(str(out / "views.png"))
    assert strip.shape[1] == 2 * 160 and strip.shape[0] >= 2 * 120
    assert strip.std() > 10


EVAL_CONF = CONF.parent / "eval"


@pytest.mark.parametrize("form", ["separate", "joined"])
def test_null_overrides_nested_in_the_agent_are_none(form):
    """A null two levels into the agent's settings reached it as the text 'None': refused for
    a float, silently a checkpoint path named 'None'."""
    nulls = ["--agent.approach.scan", "false", "--agent.approach.stop_similarity", "null"]
    nulls += ["--agent.distance.checkpoint", "~"]
    if form == "joined":
        nulls = [f"{key}={value}" for key, value in zip(nulls[::2], nulls[1::2])]
    parsed = parse_command("nrns eval run", eval_run, ["--config", str(EVAL_CONF / "nrns.yaml"), *nulls])
    agent = parsed.kwargs["agent"]
    assert agent.approach.stop_similarity is None and agent.approach.scan is False
    assert agent.distance.checkpoint is None
    assert agent.approach.confirm is True and agent.look_margin == 0.1  # the rest of the file stands
    written = parse_command("nrns eval run", eval_run, ["--config", parsed.config_yaml]).kwargs["agent"]
    assert (written.approach.stop_similarity, written.distance.checkpoint) == (None, None)  # kept in config.yaml


@pytest.mark.parametrize(
    "override, expected",
    [
        ("--agent.approach.stop_distance=null", "agent.approach.stop_distance is null; expected float"),
        ("--agent.switch_threshold=null", "agent.switch_threshold is null; expected float"),
        ("--world.camera.height=null", "world.camera.height is null; expected PositiveInt"),
    ],
)
def test_null_where_none_is_not_allowed_names_the_key(override, expected):
    with pytest.raises(ConfigError, match=re.escape(expected)):
        parse_command("nrns eval run", eval_run, ["--config", str(EVAL_CONF / "nrns.yaml"), override])
