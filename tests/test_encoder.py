"""Encoder checkpoints, the feature cache, pose-contrastive pairs, place recognition."""

import os
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torchvision

from nrns.agent.behavior import BCAgentSpec
from nrns.agent.spec import AgentSpec
from nrns.data.datamodules import pose_positive_pairs
from nrns.data.shards import VideoDataset
from nrns.errors import CheckpointError, ConfigError
from nrns.eval.place_recognition import far_likeness, retrieval_hits, separation_auc, stop_likeness
from nrns.models.checkpoints import save_state_dict
from nrns.models.encoder import (
    EpisodeFeatures,
    ResNetEncoder,
    build_encoder,
    encode_frame,
    encode_frames,
    encode_new_frames,
    inference_encoder,
    load_trunk,
    onnx_graph,
    onnx_graphs,
    onnx_trunk,
)
from nrns.models.encoder_config import AgentEncoderConfig, EncoderConfig, encoder_key
from nrns.models.encoder_onnx import CALIBRATION_FRAMES, calibration_frames


def test_places365_style_checkpoint_loads(tmp_path):
    """As the published resnet18_places365.pth.tar: DataParallel keys, a 365-way classifier,
    and no batch-norm step counters (saved by PyTorch before 0.4)."""
    torch.manual_seed(1)
    places = torchvision.models.resnet18(weights=None, num_classes=365)
    weights = {f"module.{k}": v for k, v in places.state_dict().items() if not k.endswith("num_batches_tracked")}
    state = {"state_dict": weights}
    torch.save(state, tmp_path / "resnet18_places365.pth.tar")
    encoder = build_encoder(EncoderConfig(checkpoint=tmp_path / "resnet18_places365.pth.tar"))
    torch.testing.assert_close(encoder.trunk.conv1.weight, places.conv1.weight)
    torch.testing.assert_close(encoder.trunk.layer4[1].bn2.running_var, places.layer4[1].bn2.running_var)


def test_own_checkpoint_round_trip_and_features(tmp_path):
    encoder = build_encoder(EncoderConfig(seed=3, input_height=48, input_width=64))
    save_state_dict(encoder.trunk, tmp_path / "mine.pt")
    loaded = build_encoder(EncoderConfig(checkpoint=tmp_path / "mine.pt", seed=99, input_height=48, input_width=64))
    frames = torch.randint(0, 256, (5, 60, 80, 3), dtype=torch.uint8)
    torch.testing.assert_close(encode_frames(encoder, frames), encode_frames(loaded, frames))
    assert encode_frames(encoder, frames).shape == (5, 512)
    # A saved ResNetEncoder (keys "trunk.*", as train's network.pt) loads too.
    torch.save(encoder.state_dict(), tmp_path / "network.pt")
    load_trunk(ResNetEncoder(48, 64), tmp_path / "network.pt")


def test_inference_encoder_is_built_once_and_follows_its_checkpoint(tmp_path):
    config = EncoderConfig(seed=4, input_height=48, input_width=64)
    assert inference_encoder(config) is inference_encoder(EncoderConfig(seed=4, input_height=48, input_width=64))
    assert inference_encoder(config) is not inference_encoder(EncoderConfig(seed=5, input_height=48, input_width=64))
    encoder = build_encoder(config)
    save_state_dict(encoder.trunk, tmp_path / "w.pt")
    first = inference_encoder(EncoderConfig(checkpoint=tmp_path / "w.pt", input_height=48, input_width=64))
    with torch.no_grad():
        encoder.trunk.conv1.weight.add_(1.0)
    save_state_dict(encoder.trunk, tmp_path / "w.pt")
    os.utime(tmp_path / "w.pt", ns=(1, 1))
    second = inference_encoder(EncoderConfig(checkpoint=tmp_path / "w.pt", input_height=48, input_width=64))
    assert second is not first
    torch.testing.assert_close(second.trunk.conv1.weight, encoder.trunk.conv1.weight)


def test_episode_features_encode_each_distinct_frame_once():
    config = EncoderConfig(seed=6, input_height=48, input_width=64)
    forwards = []
    hook = inference_encoder(config).trunk.register_forward_hook(lambda *_: forwards.append(1))
    try:
        frame = np.random.default_rng(0).integers(0, 256, (60, 80, 3), dtype=np.uint8)
        nudged = frame.copy()
        nudged[30, 40, 1] ^= 1
        features = EpisodeFeatures(config)
        first = features(frame)
        assert len(forwards) == 1
        assert torch.equal(features(frame.copy()), first)
        assert len(forwards) == 1
        assert not torch.equal(features(nudged), first)
        assert len(forwards) == 2
        assert torch.equal(features(frame[:, ::-1][:, ::-1]), first)  # a view of the same pixels
        assert len(forwards) == 2
        features.clear()
        features(frame)
        assert len(forwards) == 3
        assert torch.equal(first, encode_frame(config, frame))
    finally:
        hook.remove()


def test_onnx_runtime_gives_torch_features_whatever_the_batch(tmp_path):
    """ONNX Runtime runs the trunk the checkpoint holds: each frame's features within 1e-5 of
    torch's, and a frame's features the same alone and in a batch."""
    encoder = build_encoder(EncoderConfig(seed=7, input_height=48, input_width=64))
    save_state_dict(encoder.trunk, tmp_path / "w.pt")
    config = EncoderConfig(checkpoint=tmp_path / "w.pt", input_height=48, input_width=64)
    frames = np.random.default_rng(1).integers(0, 256, (5, 60, 80, 3), dtype=np.uint8)
    alone = torch.cat([encode_frame(config, frame, "onnx") for frame in frames])
    torch.testing.assert_close(alone, torch.cat([encode_frame(config, frame) for frame in frames]), atol=1e-5, rtol=0)
    with torch.inference_mode():
        batched = onnx_trunk(config)(inference_encoder(config).preprocess(torch.as_tensor(frames)))
    assert torch.equal(batched, alone)
    assert onnx_trunk(config) is onnx_trunk(config)
    with pytest.raises(ValueError, match="encoder runtime must be one of onnx, onnx-int8, torch, got 'tf'"):
        encode_frame(config, frames[0], "tf")


def test_new_frames_of_several_episodes_encoded_together_get_their_features_alone():
    config = EncoderConfig(seed=8, input_height=48, input_width=64)
    frames = np.random.default_rng(2).integers(0, 256, (3, 60, 80, 3), dtype=np.uint8)
    caches = [EpisodeFeatures(config, "onnx") for _ in frames]
    known = caches[1](frames[1])
    assert encode_new_frames(caches, list(frames)) == [1, 0, 1]
    for cache, frame in zip(caches, frames):
        assert torch.equal(cache(frame), encode_frame(config, frame, "onnx"))
    assert caches[1](frames[1]) is known
    with pytest.raises(ValueError, match="only by one encoder on ONNX Runtime"):
        encode_new_frames([EpisodeFeatures(config, "torch")], [frames[0]])


def test_int8_runtime_calibrates_on_a_dataset_and_stays_close_to_the_float_features(tiny_graphs, tmp_path):
    """``onnx-int8`` quantizes the checkpoint's trunk on a video dataset's frames: each
    feature within a small angle of the float graph's but not equal to it (it is quantized),
    the same calibration frames each time, and the same features in a batch and alone."""
    videos = {split: folder.parents[1] for split, folder in tiny_graphs.items()}
    encoder = build_encoder(EncoderConfig(seed=11, input_height=48, input_width=64))
    save_state_dict(encoder.trunk, tmp_path / "w.pt")
    config = AgentEncoderConfig(
        checkpoint=tmp_path / "w.pt", input_height=48, input_width=64, runtime="onnx-int8", calibration=videos["train"]
    )
    chosen = calibration_frames(videos["train"], "agent.encoder.calibration")
    assert chosen.shape == (CALIBRATION_FRAMES, 60, 80, 3) and chosen.dtype == np.uint8
    assert np.array_equal(chosen, calibration_frames(videos["train"], "agent.encoder.calibration"))
    frames = np.concatenate(
        [VideoDataset(videos["val"]).load(v).rgb[::4] for v in VideoDataset(videos["val"]).video_ids]
    )
    quantized = torch.cat([encode_frame(config, frame, "onnx-int8") for frame in frames])
    exact = torch.cat([encode_frame(config, frame, "onnx") for frame in frames])
    likeness = torch.nn.functional.cosine_similarity(quantized, exact)
    assert likeness.min() > 0.995 and not torch.equal(quantized, exact)
    caches = [EpisodeFeatures(config, "onnx-int8") for _ in frames[:3]]
    assert encode_new_frames(caches, list(frames[:3])) == [1, 1, 1]
    assert all(torch.equal(c(f), q[None]) for c, f, q in zip(caches, frames[:3], quantized[:3]))
    trunk = onnx_trunk(config, runtime="onnx-int8")
    assert trunk is onnx_trunk(config, runtime="onnx-int8") and trunk is not onnx_trunk(config)


def test_an_evaluation_worker_starts_with_the_quantized_graph_its_evaluator_made(
    tiny_graphs, tmp_path, monkeypatch, apartment_config
):
    """The evaluator quantizes the trunk when it checks the agent and hands the graph to
    its workers (`_init_worker`), which neither read calibration frames nor quantize again."""
    import nrns.models.checkpoints as checkpoints
    import nrns.models.encoder as encoder_module
    import nrns.models.encoder_onnx as encoder_onnx
    from nrns.eval.runner import EvalConfig, _init_worker, _worker

    videos = tiny_graphs["train"].parents[1]
    save_state_dict(build_encoder(EncoderConfig(seed=13, input_height=48, input_width=64)).trunk, tmp_path / "w.pt")
    config = AgentEncoderConfig(
        checkpoint=tmp_path / "w.pt", input_height=48, input_width=64, runtime="onnx-int8", calibration=videos
    )
    spec = BCAgentSpec(encoder=config)
    AgentSpec.check(spec)
    frame = VideoDataset(videos).load(VideoDataset(videos).video_ids[0]).rgb[0]
    expected = encode_frame(config, frame, "onnx-int8")
    handed = onnx_graphs()
    graph = onnx_graph(config, runtime="onnx-int8")
    assert handed and any(g is graph for g in handed.values())

    def refused(*args, **kwargs):
        raise AssertionError("the worker calibrated and quantized again")

    monkeypatch.setattr(encoder_module, "_onnx_graphs", {})  # a fresh worker process
    monkeypatch.setattr(checkpoints, "_shared", {})
    monkeypatch.setattr(encoder_onnx, "calibration_frames", refused)
    monkeypatch.setattr(encoder_onnx, "quantized", refused)
    monkeypatch.setattr(torch, "set_num_threads", lambda n: None)  # keep the test process's threads
    _init_worker(apartment_config, spec, EvalConfig(), "none", None, handed)
    _worker.pop("sim").close()
    assert torch.equal(encode_frame(config, frame, "onnx-int8"), expected)


def test_int8_runtime_without_its_calibration_frames_is_refused_with_the_key(tmp_path):
    spec = BCAgentSpec(encoder=AgentEncoderConfig(seed=12, input_height=48, input_width=64, runtime="onnx-int8"))
    with pytest.raises(ConfigError, match=r"agent.encoder.runtime is onnx-int8, which needs agent.encoder.calibration"):
        AgentSpec.check(spec)
    (tmp_path / "empty").mkdir()
    spec.encoder.calibration = tmp_path / "empty"
    with pytest.raises(ConfigError, match=r"agent.encoder.calibration: .*empty/manifest.jsonl: manifest is missing"):
        AgentSpec.check(spec)
    with pytest.raises(ValueError, match=r"'torch' does not run on ONNX Runtime, expected one of onnx, onnx-int8"):
        onnx_trunk(spec.encoder, runtime="torch")


def test_an_agent_on_onnx_without_onnxruntime_is_refused_before_it_runs(monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    spec = BCAgentSpec(encoder=AgentEncoderConfig(seed=123, input_height=48, input_width=64))
    with pytest.raises(ConfigError, match=r"agent.encoder.runtime is onnx, which needs onnxruntime"):
        AgentSpec.check(spec)  # the encoder's part of the check (this spec has no network file to read)


def test_bad_checkpoints_are_named(tmp_path):
    with pytest.raises(CheckpointError, match=r"nope.pt: checkpoint file does not exist \(encoder.checkpoint\)"):
        build_encoder(EncoderConfig(checkpoint=tmp_path / "nope.pt"))
    torch.save({"weight": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match=r"other.pt: not a checkpoint of ResNet \(encoder.checkpoint\)"):
        build_encoder(EncoderConfig(checkpoint=tmp_path / "other.pt"))


def test_encoder_key_follows_weights_and_resolution(tmp_path):
    assert encoder_key(EncoderConfig(seed=2)) != encoder_key(EncoderConfig(seed=3))
    assert encoder_key(EncoderConfig(input_height=48)) != encoder_key(EncoderConfig())
    encoder = build_encoder(EncoderConfig())
    save_state_dict(encoder.trunk, tmp_path / "a.pt")
    key = encoder_key(EncoderConfig(checkpoint=tmp_path / "a.pt"))
    with torch.no_grad():
        encoder.trunk.conv1.weight.add_(1.0)
    save_state_dict(encoder.trunk, tmp_path / "a.pt")
    assert encoder_key(EncoderConfig(checkpoint=tmp_path / "a.pt")) != key


def test_features_are_cached_beside_the_dataset(tmp_path):
    from nrns.data.features import FeatureStore
    from nrns.data.shards import VideoDataset
    from tests.helpers import make_dataset, tiny_video

    make_dataset(tmp_path, [tiny_video(video_id="toy_v0000"), tiny_video(video_id="toy_v0001", frames=3)])
    store = FeatureStore(VideoDataset(tmp_path), EncoderConfig(input_height=32, input_width=32)).compute(progress=False)
    assert store.folder == tmp_path / "features" / "random-0-32x32"
    assert store.get("toy_v0001").shape == (3, 512)
    stamps = {p: p.stat().st_mtime_ns for p in store.folder.glob("*.npz")}
    store.compute(progress=False)
    assert {p: p.stat().st_mtime_ns for p in store.folder.glob("*.npz")} == stamps


def test_pose_positive_pairs():
    odometry = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [3.0, 0, 0], [0.25, 0, np.pi]])
    pairs = {tuple(p) for p in pose_positive_pairs(odometry, max_distance=0.5, max_heading_deg=20)}
    assert pairs == {(0, 2)}  # (0, 1) too few frames apart, 3 too far, 4 faces the other way


def test_retrieval_on_hand_made_features():
    poses = np.array([[0, 0, 0], [5, 0, 0], [0.2, 0, 0], [5.1, 0, 0]], dtype=float)
    video = np.array([0, 0, 1, 1])
    right = np.array([[1, 0], [0, 1], [1, 0.1], [0.1, 1]], dtype=float)
    assert retrieval_hits(right, poses, video, 1, 1.0, 30.0) == (4, 4)
    swapped = np.array([[1, 0], [0, 1], [0.1, 1], [1, 0.1]], dtype=float)
    assert retrieval_hits(swapped, poses, video, 1, 1.0, 30.0) == (0, 4)


def test_scene_batches_hold_one_scene_each_and_change_every_epoch():
    from nrns.data.datamodules import SceneBatches

    scenes = ["a"] * 10 + ["b"] * 7 + ["c"] * 3
    sampler = SceneBatches(scenes, batch_size=3, seed=0)
    first, again = list(sampler), list(sampler)
    sampler.set_epoch(1)
    second = list(sampler)
    assert len(first) == len(sampler) == 3 + 2 + 1
    for batch in first:
        assert len(batch) == 3 and len({scenes[i] for i in batch}) == 1
    assert first == again and first != second, "the order is the epoch's (a resumed run gets it again)"


def test_the_same_place_seen_again_is_no_negative():
    from nrns.models.pretrain import ContrastivePretraining

    module = ContrastivePretraining(negative_distance=2.0, negative_heading_deg=45.0)
    places = torch.tensor(
        [
            [0, 0.0, 0.0, 0.0],
            [0, 1.0, 0.0, 0.3],  # same video, 1 m and 17 degrees away: the same place
            [0, 3.0, 0.0, 0.0],  # 3 m away: a negative
            [0, 0.5, 0.0, 1.5],  # 86 degrees turned: a negative
            [1, 0.0, 0.0, 0.0],  # another video: a negative
        ]
    )
    same = module.same_place(places)
    assert same.nonzero().tolist() == [[0, 1], [1, 0]]


def test_a_fine_tune_starts_from_a_training_checkpoint_at_another_input_size(tmp_path):
    from nrns.models.pretrain import ContrastivePretraining

    torch.manual_seed(0)
    pretrained = ContrastivePretraining(network=ResNetEncoder(48, 64))
    adam = pretrained.configure_optimizers()
    pretrained.projection(torch.randn(2, 512)).sum().backward()
    adam.step()
    checkpoint = {"state_dict": pretrained.state_dict(), "optimizer_states": [adam.state_dict()]}
    torch.save(checkpoint, tmp_path / "last.ckpt")
    finetune = ContrastivePretraining(network=ResNetEncoder(96, 128), init_checkpoint=tmp_path / "last.ckpt")
    assert finetune.network.input_size == (96, 128)
    for name, weights in pretrained.state_dict().items():
        assert torch.equal(finetune.state_dict()[name], weights), f"{name}: the encoder and its projection head"
    moments = finetune.configure_optimizers().state_dict()["state"]
    assert moments.keys() == adam.state_dict()["state"].keys() and moments, "Adam's moments carry over"
    torch.save({"state_dict": pretrained.state_dict()}, tmp_path / "weights_only.ckpt")
    with pytest.raises(CheckpointError, match="weights_only.ckpt: no optimizer state"):
        ContrastivePretraining(network=ResNetEncoder(96, 128), init_checkpoint=tmp_path / "weights_only.ckpt")
    save_state_dict(ResNetEncoder(48, 64), tmp_path / "network.pt")
    with pytest.raises(CheckpointError, match=r"network.pt: not a checkpoint of ContrastivePretraining \(model"):
        ContrastivePretraining(init_checkpoint=tmp_path / "network.pt")  # the trunk alone: no projection head


def test_graded_loss_asks_likeness_to_fall_with_distance_within_a_video():
    from nrns.models.pretrain import ContrastivePretraining

    module = ContrastivePretraining(distance_weight=1.0, distance_scale=1.0)
    places = torch.tensor([[0, 0.0, 0.0, 0.0], [0, 1.0, 0.0, 0.0], [0, 4.0, 0.0, 0.0], [1, 0.0, 0.0, 0.0]])
    distance = torch.cdist(places[:, 1:3], places[:, 1:3])
    following, reversed_likeness = 1 - distance / 4, distance / 4
    assert module.graded_loss(following, places) < module.graded_loss(reversed_likeness, places)
    other_video_changed = following.clone()
    other_video_changed[:3, 3] = 5.0
    torch.testing.assert_close(module.graded_loss(other_video_changed, places), module.graded_loss(following, places))
    alone = places.clone()
    alone[:, 0] = torch.arange(4.0)
    assert module.graded_loss(following, alone) == 0


def test_pose_partners_stand_within_range_of_their_first_frame():
    from nrns.data.datamodules import pose_partners

    odometry = np.array([[0, 0, 0], [0.5, 0, np.pi], [1.0, 0.5, 0], [4.0, 0, 0], [9.0, 0, 0]])
    partners = pose_partners(odometry, np.array([0, 0, 0, 0, 3, 4]), 1.5, np.random.default_rng(0))
    assert set(partners[:4]) <= {1, 2} and partners[4] == 3, "a frame with no other near keeps itself"
    assert partners[5] == 4


def test_third_frames_come_with_their_pose_in_the_first_frame(tiny_graphs):
    from nrns.data.datamodules import FramePairData
    from nrns.geometry import Pose2, relative_pose

    root = tiny_graphs["train"].parent.parent
    data = FramePairData(root, tiny_graphs["val"].parent.parent, pose_range=1.5, num_workers=0)
    data.setup("fit")
    pairs = data.datasets["train"]
    dataset = VideoDataset(root)
    odometry = [dataset.motion(v)["odometry"] for v in dataset.video_ids]
    numbers = sorted({int(n) for n in pairs.places[:, 0]})
    for index in range(0, len(pairs), 5):
        first, second, place, third, relative = pairs[index]
        video_number, a, _, c = pairs.pairs[index]
        poses = odometry[numbers[video_number]]
        expected = relative_pose(Pose2(*poses[a]), Pose2(*poses[c]))
        torch.testing.assert_close(relative[:2], torch.tensor([expected.x, expected.y]).float())
        assert abs(np.angle(np.exp(1j * (float(relative[2]) - expected.heading)))) < 1e-5
        assert np.hypot(expected.x, expected.y) <= 1.5 and third.shape == first.shape
    with pytest.raises(ConfigError, match="data.init_args.pose_range is -1"):
        FramePairData(root, root, pose_range=-1.0)


def test_pose_term_learns_where_a_view_stands_from_features_that_tell_it():
    """Features of the third frame that hold its ahead and left (the first's all ones): the head
    learns the pose to centimetres; a pose weight without third frames, or these without it,
    is refused."""
    from nrns.models.pretrain import ContrastivePretraining

    torch.manual_seed(0)
    module = ContrastivePretraining(network=ResNetEncoder(48, 64), pose_weight=1.0, pose_scale=3.0)
    module.log = lambda *args, **kwargs: None
    relative = torch.cat([torch.rand(256, 2) * 4 - 2, torch.zeros(256, 1)], dim=1)
    first = torch.ones(256, 512)
    third = torch.zeros(256, 512)
    third[:, :2] = relative[:, :2]
    adam = torch.optim.Adam(module.pose_head.parameters(), lr=3e-3)
    before = module.pose_loss(first, third, relative, "val").item()
    for _ in range(400):
        adam.zero_grad()
        module.pose_loss(first, third, relative, "train").backward()
        adam.step()
    predicted = module.pose_head(torch.cat([first, third, first * third], dim=1)).detach()
    assert module.pose_loss(first, third, relative, "val").item() < before / 20
    assert (predicted[:, :2] * 3.0 - relative[:, :2]).norm(dim=1).mean() < 0.1
    frames = torch.zeros(4, 48, 64, 3, dtype=torch.uint8)
    places = torch.zeros(4, 4)
    with pytest.raises(ConfigError, match="pose_weight 1.0 with no third frames"):
        module._step((frames, frames, places), "val")
    with pytest.raises(ConfigError, match="pose_weight 0.0 with third frames"):
        ContrastivePretraining(network=ResNetEncoder(48, 64))._step(
            (frames, frames, places, frames, places[:, :3]), "val"
        )


def test_far_likeness_follows_distance_only_when_the_features_do():
    """One query (video 0) and other-video frames 0.5-9 m away: likeness falling with distance
    correlates fully; frames outside 1-8 m and of the query's own video are not candidates."""
    metres = np.array([0.0, 0.5, 1.5, 3.0, 5.0, 7.0, 9.0, 2.0])
    poses = np.stack([metres, np.zeros(8), np.zeros(8)], axis=1)
    video = np.array([0, 1, 1, 1, 1, 1, 1, 0])
    angle = metres / 10
    following = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    correlation, alike, mean, queries = far_likeness(following, poses, video, stride=100)
    assert queries == 1 and correlation == pytest.approx(1.0)
    assert alike == pytest.approx(1.5) and mean == pytest.approx((1.5 + 3 + 5 + 7) / 4)
    reversed_likeness = np.stack([np.cos(1 - angle), np.sin(1 - angle)], axis=1)
    reversed_likeness[0] = following[0]
    correlation, alike, _, _ = far_likeness(reversed_likeness, poses, video, stride=100)
    assert correlation == pytest.approx(-1.0) and alike == pytest.approx(7.0)


def test_stop_likeness_separates_stop_worthy_pairs_from_far_ones():
    """A query (video 0) and other-video frames: one 0.5 m away facing the same way (near),
    one 0.5 m away turned 90 degrees (neither side), 2 m and 3 m away facing the same way and
    1.8 m away turned 90 degrees (far), 6 m away and one of the query's own video (neither). A
    failing side narrowed to 1-2.5 m within 45 degrees keeps only the frame 2 m away."""
    poses = np.array(
        [[0, 0, 0], [0.5, 0, 0], [0.5, 0, np.pi / 2], [2, 0, 0], [3, 0, 0], [6, 0, 0], [0.2, 0, 0], [1.8, 0, np.pi / 2]]
    )
    video = np.array([0, 1, 1, 1, 1, 1, 0, 1])
    angle = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.0, 0.6])
    features = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    near, far = stop_likeness(features, poses, video, stride=100)
    np.testing.assert_allclose(near, [np.cos(0.1)])
    np.testing.assert_allclose(far, [np.cos(0.3), np.cos(0.4), np.cos(0.6)])
    _, facing = stop_likeness(features, poses, video, stride=100, far=(1.0, 2.5), far_heading_deg=45.0)
    np.testing.assert_allclose(facing, [np.cos(0.3)])
    assert separation_auc(near, far) == 1.0
    assert separation_auc(far, near) == 0.0
    assert separation_auc(np.array([0.5, 0.9]), np.array([0.5])) == 0.75, "a tie counts half"
    assert np.isnan(separation_auc(near, np.zeros(0)))


def test_place_recognition_prints_the_stop_likeness_of_each_encoder(tiny_graphs, capsys):
    from nrns.cli import main as cli

    dataset = Path(tiny_graphs["val"]).parent.parent
    cli(
        [
            "eval",
            "place-recognition",
            "--dataset",
            str(dataset),
            "--encoder.input_height",
            "48",
            "--encoder.input_width",
            "64",
            "--stop_thresholds",
            "[0.9, 0.99]",
        ]
    )
    lines = [line for line in capsys.readouterr().out.splitlines() if "stop likeness" in line]
    assert len(lines) == 2, "one line for the random encoder and one for this one"
    assert "AUC" in lines[0] and "0.9: " in lines[0] and "0.99: " in lines[0]
    assert "1.5-4 m away at any heading" in lines[0]
    band = ["--stop_far", "[1.0, 2.0]", "--stop_far_heading_deg", "45"]
    cli(["eval", "place-recognition", "--dataset", str(dataset), "--stride", "9", *band])
    lines = [line for line in capsys.readouterr().out.splitlines() if "stop likeness" in line]
    assert len(lines) == 2 and "1-2 m away within 45 deg" in lines[1]
    assert cli(["eval", "place-recognition", "--dataset", str(dataset), "--stop_far", "[2.0, 1.0]"]) == 2
    assert "stop_far: expected a band (min, max) of metres" in capsys.readouterr().err
