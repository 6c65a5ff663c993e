"""Training datasets read their items from the shards and caches on demand: each item equals
what decoding the whole file gives, damage found late is named, and what a dataset holds is
its index, not its data."""

import os
import pickle
import zipfile

import numpy as np
import pytest
import torch
from torch_geometric.data import Batch

from nrns.data.features import FeatureStore
from nrns.data.graphs import VideoGraph
from nrns.data.npz import gather_rows, stored_array, write_npz
from nrns.data.samples import distance_sample
from nrns.data.shards import VideoDataset, read_shard
from nrns.errors import ConfigError, InputError, ShardError
from tests.helpers import make_dataset, tiny_video


def test_rows_read_in_place_are_the_rows_of_the_file(tmp_path):
    values = np.arange(60, dtype=np.float32).reshape(12, 5)
    write_npz(tmp_path / "a.npz", {"values": values, "name": np.array("x")})
    stored = stored_array(tmp_path / "a.npz", "values", InputError)
    np.testing.assert_array_equal(stored.read(3, 7), values[3:7])
    np.testing.assert_array_equal(stored.rows(np.array([9, 0, 9])), values[[9, 0, 9]])
    with pytest.raises(InputError, match=r"a.npz: rows 10..13 are outside the stored 12"):
        stored.read(10, 13)
    with pytest.raises(InputError, match=r"a.npz: member name.npy is <U1 \(\), expected an array of rows"):
        stored_array(tmp_path / "a.npz", "name", InputError)
    np.savez_compressed(tmp_path / "packed.npz", values=values)
    with pytest.raises(InputError, match=r"packed.npz: cannot be read in place \(member values.npy\): is compressed"):
        stored_array(tmp_path / "packed.npz", "values", InputError)
    (tmp_path / "a.npz").write_bytes((tmp_path / "a.npz").read_bytes()[: stored.offset + 100])
    with pytest.raises(InputError, match=r"a.npz: truncated since it was indexed"):
        stored.read(0, 12)


def test_rows_gathered_from_several_files_come_in_the_order_asked(tmp_path):
    values = [np.arange(40, dtype=np.float32).reshape(8, 5) + 100 * i for i in range(3)]
    for i, array in enumerate(values):
        write_npz(tmp_path / f"{i}.npz", {"values": array, "ints": array.astype(np.int64)})
    stored = [stored_array(tmp_path / f"{i}.npz", "values", InputError) for i in range(3)]
    which, rows = np.array([2, 0, 2, 2, 1, 0, 2]), np.array([5, 7, 4, 5, 0, 6, 6])
    expected = np.stack([values[w][r] for w, r in zip(which, rows)])
    np.testing.assert_array_equal(gather_rows(stored, which, rows), expected)
    np.testing.assert_array_equal(gather_rows(stored, which[:1], rows[:1]), expected[:1])
    other = stored_array(tmp_path / "1.npz", "ints", InputError)
    with pytest.raises(InputError, match=r"1.npz: rows of int64 \(5,\), expected as .*0.npz"):
        gather_rows([stored[0], other], np.array([0, 1]), np.array([0, 0]))
    with pytest.raises(InputError, match=r"2.npz: rows 8..9 are outside the stored 8"):
        gather_rows(stored, np.array([0, 2]), np.array([0, 8]))


def test_frames_read_one_at_a_time_are_the_decoded_video_and_late_damage_is_named(tmp_path):
    make_dataset(tmp_path, [tiny_video(frames=6)])
    dataset = VideoDataset(tmp_path)
    motion, frames = dataset.stored("toy_v0000")
    video = read_shard(tmp_path / "videos/toy_v0000.npz")
    assert len(frames) == 6
    np.testing.assert_array_equal(motion["odometry"], video.odometry)
    for t in range(6):
        np.testing.assert_array_equal(frames.frame(t), video.rgb[t])
    shard = tmp_path / "videos/toy_v0000.npz"
    data = bytearray(shard.read_bytes())
    start = frames.blob.offset + int(frames.offsets[2])
    data[start + 40 : start + 60] = bytes(20)  # inside frame 2's PNG, after the dataset was indexed
    shard.write_bytes(bytes(data))
    with pytest.raises(ShardError, match=r"toy_v0000.npz: field rgb_png: frame 2 is not a valid PNG"):
        frames.frame(2)
    with pytest.raises(ShardError, match="checksum mismatch"):
        dataset.stored("toy_v0000")


def test_a_shard_whose_offsets_overrun_its_frames_is_refused_before_training(tmp_path):
    make_dataset(tmp_path, [tiny_video(frames=4)])
    shard = tmp_path / "videos/toy_v0000.npz"
    with zipfile.ZipFile(shard) as archive:
        arrays = {info.filename[:-4]: np.load(archive.open(info)) for info in archive.infolist()}
    arrays["rgb_offsets"] = arrays["rgb_offsets"] * 2
    write_npz(shard, arrays)
    with pytest.raises(ShardError, match=r"toy_v0000.npz: field rgb_offsets does not describe 4 frames in rgb_png"):
        from nrns.data.shards import read_stored

        read_stored(shard)


def _pickled_bytes(dataset) -> int:
    return len(pickle.dumps(dataset))


def test_frame_pairs_are_read_from_the_shards(tiny_graphs):
    from nrns.data.datamodules import FramePairData

    data = FramePairData(tiny_graphs["train"].parent.parent, tiny_graphs["val"].parent.parent, num_workers=0)
    data.setup("fit")
    pairs = data.datasets["train"]
    dataset = VideoDataset(tiny_graphs["train"].parent.parent)
    videos = [read_shard(dataset.root / e["file"]) for e in dataset.entries]
    numbers = [n for n, v in enumerate(videos) if len(pairs.places) and (pairs.places[:, 0] == n).any()]
    for index in range(0, len(pairs), 7):
        first, second, place = pairs[index]
        video_number, a, b, _ = pairs.pairs[index]
        video = videos[numbers[video_number]]
        assert int(place[0]) == numbers[video_number]
        torch.testing.assert_close(first, torch.from_numpy(video.rgb[a]))
        torch.testing.assert_close(second, torch.from_numpy(video.rgb[b]))
    frame_bytes = sum(v.rgb.nbytes for v in videos)
    assert _pickled_bytes(pairs) < frame_bytes / 20, "the dataset holds its index, not the frames"


def test_target_pairs_read_their_two_views_from_the_feature_cache(tiny_graphs):
    from nrns.data.datamodules import TargetData

    data = TargetData(tiny_graphs["train"], tiny_graphs["val"], samples_per_scene=300, num_workers=0)
    data.setup("fit")
    pairs = data.datasets["train"]
    store = FeatureStore.of_graphs(tiny_graphs["train"])
    for index in range(0, len(pairs), 11):
        item = pairs[index]
        features = store.get(pairs.sources[pairs.index["source"][index]].path.stem)
        torch.testing.assert_close(item["current"], torch.from_numpy(features[pairs.index["current"][index]]))
        torch.testing.assert_close(item["goal"], torch.from_numpy(features[pairs.index["goal"][index]]))
        assert float(item["switch"]) == pairs.index["switch"][index]
    batch, val = next(iter(data.val_dataloader())), data.datasets["val"]
    for name, values in batch.items():  # batches come collated from `__getitems__`, as items would be
        torch.testing.assert_close(values, torch.stack([val[i][name] for i in range(len(values))]), msg=name)
    cache_bytes = sum(store.get(v).nbytes for v in store.dataset.video_ids)
    assert _pickled_bytes(pairs) < cache_bytes, "the dataset holds its index, not the features"


def test_distance_samples_are_made_from_their_graph_and_exemplar_frames(tiny_graphs):
    from nrns.data.datamodules import DistanceData

    data = DistanceData(tiny_graphs["train"], tiny_graphs["val"], samples_per_scene=40, num_workers=0)
    data.setup("fit")
    samples = data.datasets["train"]
    store = FeatureStore.of_graphs(tiny_graphs["train"])
    assert len(samples) > 0
    for index in range(0, len(samples), 5):
        number, start, t, goal, _ = samples.items[index]
        graph = VideoGraph.load(samples.graphs[number].path)
        features = graph.feature.copy()
        features[graph.explored] = store.get(graph.video_id)[graph.frame[graph.explored]]
        expected = distance_sample(graph, int(t), int(goal), "spots", features, int(start))
        item = samples[index]
        np.testing.assert_array_equal(item.x.numpy(), expected.x)
        np.testing.assert_array_equal(item.distance.numpy(), expected.distance)
        np.testing.assert_array_equal(item.edge_index.numpy(), expected.edge_index)
    batch, val = next(iter(data.val_dataloader())), data.datasets["val"]
    expected = Batch.from_data_list([val[i] for i in range(batch.num_graphs)])
    assert set(batch.keys()) == set(expected.keys()) and batch.num_graphs == expected.num_graphs
    for name in expected.keys():  # batches come collated from `__getitems__`, as PyG collates items
        torch.testing.assert_close(batch[name], expected[name], msg=name)


def test_a_member_goal_frame_is_another_frame_of_the_goal_node_than_its_exemplar(tiny_graphs):
    from nrns.data.datamodules import DistanceData

    def samples(goal_frame):
        data = DistanceData(
            tiny_graphs["train"], tiny_graphs["val"], samples_per_scene=40, goal_frame=goal_frame, num_workers=0
        )
        data.setup("fit")
        return data.datasets["train"]

    node, member = samples("node"), samples("member")
    np.testing.assert_array_equal(node.items[:, :4], member.items[:, :4])
    store = FeatureStore.of_graphs(tiny_graphs["train"])
    others = 0
    for index in range(len(member)):
        number, _, _, goal, frame = member.items[index]
        graph = VideoGraph.load(member.graphs[number].path)
        frames = store.get(graph.video_id)
        assert graph.cluster_of_frame[frame] == goal
        item, as_node = member[index], node[index]
        np.testing.assert_array_equal(item.goal.numpy()[0], frames[frame])
        np.testing.assert_array_equal(as_node.goal.numpy()[0], frames[graph.frame[goal]])
        np.testing.assert_array_equal(item.x.numpy(), as_node.x.numpy())
        if (graph.cluster_of_frame == goal).sum() > 1:
            assert frame != graph.frame[goal]
            others += 1
    assert others > 0, "the tiny graphs have clusters of several frames"
    with pytest.raises(ConfigError, match="goal_frame"):
        DistanceData(tiny_graphs["train"], tiny_graphs["val"], goal_frame="exemplar")


def test_loaders_keep_their_workers_across_epochs(tiny_graphs):
    from nrns.data.datamodules import DistanceData, FramePairData, TargetData, default_workers

    assert 0 <= default_workers() <= 4
    assert TargetData(tiny_graphs["train"], tiny_graphs["val"]).hparams.num_workers is None
    frames = FramePairData(tiny_graphs["train"].parent.parent, tiny_graphs["val"].parent.parent)
    frames.setup("fit")
    assert frames.train_dataloader().num_workers == max(1, default_workers()), "frames are decoded beside training"
    for module in (TargetData, DistanceData):
        data = module(tiny_graphs["train"], tiny_graphs["val"], samples_per_scene=20, num_workers=1)
        data.setup("fit")
        loader = data.train_dataloader()
        assert loader.num_workers == 1 and loader.persistent_workers
        assert next(iter(loader)) is not None


def test_shards_unchanged_since_their_manifest_are_not_hashed_again(tmp_path, monkeypatch):
    from nrns.data import shards

    make_dataset(tmp_path, [tiny_video(frames=6)])
    shard = tmp_path / "videos/toy_v0000.npz"
    listed = (tmp_path / shards.MANIFEST).stat().st_mtime_ns
    os.utime(shard, ns=(listed - 10**9, listed - 10**9))
    hashed, sha256_file = [], shards.sha256_file
    monkeypatch.setattr(shards, "sha256_file", lambda path: hashed.append(path) or sha256_file(path))
    VideoDataset(tmp_path).stored("toy_v0000")
    assert hashed == [], "opening a dataset does not read every frame of it"
    shard.write_bytes(shard.read_bytes())  # rewritten after the manifest: hashed again
    VideoDataset(tmp_path).motion("toy_v0000")
    assert hashed == [shard]
