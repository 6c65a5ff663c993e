"""Property tests: every reader of nrns, handed a file damaged at random (cut short, bytes
flipped, a field rewritten with another dtype or shape), either reads it (the damage was
harmless) or raises the project's input error, and nothing else."""

import gzip
import io
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nrns.data.features import FeatureStore
from nrns.data.graphs import VideoGraph, build_graph
from nrns.data.npz import write_npz
from nrns.data.shards import MANIFEST, VideoDataset, read_manifest, read_shard
from nrns.errors import InputError
from nrns.eval.episodes import load_episodes
from nrns.models.checkpoints import load_state_dict, read_state_dict
from nrns.models.encoder_config import EncoderConfig
from nrns.models.target import TargetNetwork
from tests.helpers import make_dataset, tiny_video

# Derandomized, so that CI runs the same examples every time; NRNS_FUZZ_EXAMPLES=5000 (with a
# random seed each run) searches further by hand.
FUZZ = int(os.environ.get("NRNS_FUZZ_EXAMPLES", "0"))
EXAMPLES = settings(
    max_examples=FUZZ or 120,
    derandomize=not FUZZ,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@st.composite
def damaged(draw, data: bytes) -> bytes:
    """``data`` cut short, or with up to eight bytes xor-ed with a non-zero value."""
    if draw(st.booleans()):
        return data[: draw(st.integers(0, len(data) - 1))]
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 8))):
        out[draw(st.integers(0, len(out) - 1))] ^= draw(st.integers(1, 255))
    return bytes(out)


JSON_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-3, 10**12),
    st.floats(allow_nan=True),
    st.text(max_size=70),
    st.lists(st.one_of(st.integers(), st.floats(allow_nan=True)), max_size=5),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)
OTHER_DTYPES = [np.int8, np.int32, np.int64, np.float32, np.float64, np.bool_, np.uint16]


@st.composite
def retyped(draw, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``arrays`` with one field cast to another dtype, or reshaped, or dropped."""
    name = draw(st.sampled_from(sorted(arrays)))
    array, out = arrays[name], dict(arrays)
    how = draw(st.sampled_from(["dtype", "shape", "scalar", "drop"]))
    if how == "drop":
        del out[name]
    elif how == "scalar":
        out[name] = array.reshape(-1)[:1].reshape(()) if array.size else np.array(0)
    elif how == "shape":
        out[name] = array.reshape(-1)[: max(0, array.size - 1)] if array.size else np.zeros(3)
    else:
        dtype = draw(st.sampled_from([d for d in OTHER_DTYPES if d != array.dtype]))
        out[name] = np.zeros(array.shape, dtype=dtype) if array.dtype.kind == "U" else array.astype(dtype)
    return out


def arrays_of(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as archive:
        return {name: archive[name] for name in archive.files}


def damage_npz(path: Path, intact: bytes, data) -> None:
    """Write ``path`` again with one field retyped, reshaped or dropped, or damaged bytes."""
    if data.draw(st.booleans()):
        write_npz(path, data.draw(retyped(arrays_of(path))))
    else:
        path.write_bytes(data.draw(damaged(intact)))


def reads_or_input_error(read) -> None:
    try:
        read()
    except InputError:
        pass


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One sound file of every kind nrns reads, in a small dataset."""
    root = tmp_path_factory.mktemp("sound")
    make_dataset(root, [tiny_video(frames=4)])
    store = FeatureStore(VideoDataset(root), EncoderConfig(input_height=32, input_width=32)).compute(progress=False)
    graph = build_graph(read_shard(root / "videos" / "toy_v0000.npz"), store.get("toy_v0000"))
    graph.save(root / "graph.npz")
    torch.save(TargetNetwork().state_dict(), root / "network.pt")
    episode = {
        "episode_id": "s_ep0000",
        "scene_id": "apartment_00900",
        "start_position": [1.0, 0.0, -2.0],
        "start_rotation": [0.0, 0.0, 0.0, 1.0],
        "goals": [{"position": [3.0, 0.0, -2.0], "rotation": [0.0, 0.0, 0.0, 1.0]}],
        "info": {"geodesic_distance": 2.0, "euclidean_distance": 2.0},
        "path_type": "straight",
        "difficulty": "easy",
    }
    (root / "episodes.json.gz").write_bytes(gzip.compress(json.dumps({"episodes": [episode]}).encode(), mtime=0))
    return root, store.path("toy_v0000")


@pytest.fixture
def scratch(files, tmp_path):
    """A copy of the sound dataset for each test, and a function that makes a file of it
    sound again (each example damages the sound file, not the last example's)."""
    root = tmp_path / "copy"
    shutil.copytree(files[0], root)

    def sound(path: Path) -> bytes:
        data = (files[0] / path.relative_to(root)).read_bytes()
        path.write_bytes(data)
        return data

    return root, root / files[1].relative_to(files[0]), sound


@EXAMPLES
@given(data=st.data())
def test_shards(scratch, data):
    root, _, sound = scratch
    shard = root / "videos" / "toy_v0000.npz"
    intact, entry = sound(shard), read_manifest(root / MANIFEST)[0]
    damage_npz(shard, intact, data)
    reads_or_input_error(lambda: read_shard(shard))
    reads_or_input_error(lambda: read_shard(shard, entry))
    reads_or_input_error(lambda: VideoDataset(root).motion("toy_v0000"))


@EXAMPLES
@given(data=st.data())
def test_graph_files(scratch, data):
    root, _, sound = scratch
    path = root / "graph.npz"
    intact = sound(path)
    damage_npz(path, intact, data)
    reads_or_input_error(lambda: VideoGraph.load(path))


@EXAMPLES
@given(data=st.data())
def test_feature_caches(scratch, data):
    root, cache, sound = scratch
    intact = sound(cache)
    damage_npz(cache, intact, data)
    reads_or_input_error(
        lambda: FeatureStore(VideoDataset(root), EncoderConfig(input_height=32, input_width=32)).get("toy_v0000")
    )


@EXAMPLES
@given(data=st.data())
def test_manifests(scratch, data):
    root, _, sound = scratch
    manifest = root / MANIFEST
    intact = sound(manifest)
    entry = json.loads(intact)
    if data.draw(st.booleans()):
        key = data.draw(st.sampled_from(sorted(entry)))
        manifest.write_text(json.dumps({**entry, key: data.draw(JSON_VALUES)}) + "\n")
    else:
        manifest.write_bytes(data.draw(damaged(intact)))

    def read():
        dataset = VideoDataset(root)
        for video_id in dataset.video_ids:
            dataset.load(video_id)

    reads_or_input_error(read)


@EXAMPLES
@given(data=st.data())
def test_episode_files(scratch, data):
    root, _, sound = scratch
    path = root / "episodes.json.gz"
    intact = sound(path)
    how = data.draw(st.sampled_from(["field", "text", "bytes"]))
    if how == "field":
        episodes = json.loads(gzip.decompress(intact))
        episode = episodes["episodes"][0]
        where = data.draw(st.sampled_from([episode, episode["goals"][0], episode["info"]]))
        where[data.draw(st.sampled_from(sorted(where)))] = data.draw(JSON_VALUES)
        path.write_bytes(gzip.compress(json.dumps(episodes).encode(), mtime=0))
    elif how == "text":
        path.write_bytes(gzip.compress(data.draw(damaged(gzip.decompress(intact))), mtime=0))
    else:
        path.write_bytes(data.draw(damaged(intact)))
    reads_or_input_error(lambda: load_episodes(path))


@settings(EXAMPLES, max_examples=FUZZ or 60)
@given(data=st.data())
def test_checkpoints(scratch, data):
    root, _, sound = scratch
    path = root / "network.pt"
    intact = sound(path)
    if data.draw(st.booleans()):
        state = torch.load(io.BytesIO(intact), weights_only=True)
        name = data.draw(st.sampled_from(sorted(state)))
        state[name] = (
            state[name].to(data.draw(st.sampled_from([torch.float64, torch.int64, torch.bool])))
            if data.draw(st.booleans())
            else state[name].flatten()[:-1]
        )
        torch.save(state, path)
    else:
        path.write_bytes(data.draw(damaged(intact)))
    reads_or_input_error(
        lambda: load_state_dict(
            TargetNetwork(), read_state_dict(path, "agent.target.checkpoint"), path, "agent.target.checkpoint"
        )
    )
