"""Scene lists of the Habitat backend: the NRNS authors' (``data/data_splits/{gibson,mp3d}/``
of their repository, shipped as ``nrns_scenes.json``) or a user's file.

NRNS's Gibson lists have no validation scenes of their own: ``scenes_valUnseen.txt`` is the
test list. They are kept as the authors had them; tune on a list of your own (a file with a
``val`` drawn from the training scenes) to keep the test scenes unseen.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from nrns.errors import ConfigError

SPLITS = ("train", "val", "test")
NRNS_LISTS = Path(__file__).with_name("nrns_scenes.json")
PREFIX = "nrns:"


def scene_lists(source: str) -> dict[str, list[str]]:
    """Each split's scene ids from ``nrns:<dataset>`` or a JSON/YAML file; `ConfigError`
    names the file and the field that is wrong."""
    if source.startswith(PREFIX):
        lists = json.loads(NRNS_LISTS.read_text())
        name = source[len(PREFIX) :]
        if name not in lists:
            raise ConfigError(f"habitat.scenes: no NRNS scene list {name!r}; expected one of {sorted(lists)}")
        return lists[name]
    path = Path(source)
    if not path.is_file():
        raise ConfigError(f"habitat.scenes: {path} does not exist (expected nrns:gibson, nrns:mp3d or a file)")
    try:
        data = yaml.safe_load(path.read_text())  # JSON is YAML too
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not a YAML or JSON scene list ({error})") from error
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping {{train: [...], val: [...], test: [...]}}")
    for split in SPLITS:
        scenes = data.get(split)
        if not isinstance(scenes, list) or not all(isinstance(s, str) and s for s in scenes):
            raise ConfigError(f"{path}: field {split} must be a list of scene ids")
    return {split: list(data[split]) for split in SPLITS}
