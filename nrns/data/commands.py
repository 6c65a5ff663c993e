"""`nrns data ...` commands."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Optional

from jsonargparse import lazy_instance
from jsonargparse.typing import PositiveInt

from nrns.agent.nrns_agent import NRNSAgentSpec
from nrns.data.graphs import GraphConfig
from nrns.data.realestate import RealEstateImportConfig
from nrns.data.videos import VideoGenerationConfig
from nrns.errors import GraphError, InputError
from nrns.eval.runner import EvalConfig
from nrns.models.encoder_config import EncoderConfig
from nrns.sim.config import WorldConfig


def videos(
    world: WorldConfig = WorldConfig(),
    videos: VideoGenerationConfig = VideoGenerationConfig(),
    out: Path = Path("runs/data/videos"),
    workers: Optional[PositiveInt] = None,
    shard: Optional[str] = None,
) -> None:
    """Generate a passive video dataset (resumable: rerun the same command to finish it).

    Args:
        world: the world the videos are recorded in (noise settings included).
        videos: how many videos, where, and with how many points.
        out: dataset folder.
        workers: worker processes; None uses every core.
        shard: ``K/N``: make only shard K of N of the videos into OUT, where the other
            shards run too; the last to finish writes the manifest.
    """
    from nrns.data.videos import generate_videos
    from nrns.journal import Shard

    entries = generate_videos(world, videos, out, workers=workers, shard=Shard.parse(shard))
    frames = sum(e["frames"] for e in entries)
    print(f"{out}: {len(entries)} videos, {frames} frames")


def _check_generation(kwargs: dict) -> None:
    from nrns.data.builder import check_dataset_settings
    from nrns.data.videos import generation_settings
    from nrns.journal import Shard

    Shard.parse(kwargs["shard"])

    check_dataset_settings(kwargs["out"], generation_settings(kwargs["world"], kwargs["videos"]))


videos.prepare = _check_generation


def import_realestate(
    source: RealEstateImportConfig = RealEstateImportConfig(),
    out: Path = Path("runs/data/realestate10k"),
    workers: Optional[PositiveInt] = None,
) -> None:
    """Import RealEstate10K clips (camera files plus extracted frames or videos) into the
    shard format, without depth (resumable like data videos).

    Args:
        source: camera files, frames, output size and scale.
        out: dataset folder.
        workers: worker processes; None uses every core.
    """
    from nrns.data.realestate import import_realestate as run_import

    entries = run_import(source, out, workers=workers)
    print(f"{out}: {len(entries)} clips, {sum(e['frames'] for e in entries)} frames")


def _check_import(kwargs: dict) -> None:
    from nrns.data.builder import check_dataset_settings
    from nrns.data.realestate import import_settings, source_clips

    source_clips(kwargs["source"])
    check_dataset_settings(kwargs["out"], import_settings(kwargs["source"]))


import_realestate.prepare = _check_import


def graphs(
    dataset: Path = Path("runs/data/apartment_videos"),
    encoder: EncoderConfig = EncoderConfig(),
    graph: GraphConfig = GraphConfig(),
    shard: Optional[str] = None,
) -> None:
    """Build a topological graph per video (features cached beside the dataset first) into
    DATASET/graphs/<encoder key>/; resumable.

    Args:
        dataset: dataset folder.
        encoder: the image encoder whose features the graphs carry.
        graph: clustering, frontier and merging settings.
        shard: ``K/N``: only shard K of N of the videos (features and graphs), beside the
            other shards.
    """
    from nrns.data.graphs import build_graphs
    from nrns.journal import Shard

    folder = build_graphs(dataset, encoder, graph, shard=Shard.parse(shard))
    print(f"graphs in {folder}")


def _graphs_folder(kwargs: dict) -> Path:
    from nrns.data.graphs import graphs_dir
    from nrns.models.encoder_config import encoder_key

    return graphs_dir(kwargs["dataset"], encoder_key(kwargs["encoder"]))


def _check_graphs(kwargs: dict) -> None:
    from nrns.data.graphs import check_graph_settings
    from nrns.data.shards import VideoDataset

    VideoDataset(kwargs["dataset"])
    check_graph_settings(kwargs["dataset"], kwargs["encoder"], kwargs["graph"])


graphs.output_folder = _graphs_folder
graphs.prepare = _check_graphs


def agent_maps(
    world: WorldConfig = WorldConfig(),
    agent: NRNSAgentSpec = lazy_instance(NRNSAgentSpec),
    evaluation: EvalConfig = EvalConfig(),
    out: Path = Path("runs/data/agent_maps"),
    workers: Optional[PositiveInt] = None,
) -> None:
    """Run the NRNS agent over an episode file of training scenes and keep every G_D
    decision it makes (its map, the goal's feature, each node's true distance) as G_D
    samples in OUT/maps/<episode>.npz (resumable: rerun the same command to finish it);
    train on them with conf/train/distance_agent_maps.yaml.

    Args:
        world: the world.
        agent: the agent whose maps are kept (its G_D drives, as in `nrns eval run`).
        evaluation: episode file (of training scenes: `nrns eval episodes --episodes.split
            train`), step limit, episodes per setting, seed.
        out: folder of the maps.
        workers: worker processes; None uses every core.
    """
    from nrns.data.agent_maps import collect_agent_maps

    records = collect_agent_maps(world, agent, evaluation, out, workers)
    decisions = sum(r["decisions"] for r in records)
    success = sum(r["metrics"]["success"] for r in records) / max(len(records), 1)
    print(f"{out}: {len(records)} episodes (success {success:.3f}), {decisions} G_D decisions")


def _check_agent_maps(kwargs: dict) -> None:
    from nrns.data.agent_maps import SETTINGS
    from nrns.eval.runner import evaluation_settings, select_episodes
    from nrns.runinfo import check_settings

    select_episodes(kwargs["evaluation"])
    kwargs["agent"].check("agent")
    settings = evaluation_settings(kwargs["world"], kwargs["agent"], kwargs["evaluation"])
    check_settings(Path(kwargs["out"]) / SETTINGS, settings, "agent maps")


agent_maps.prepare = _check_agent_maps


def inspect(dataset: Path, video: str, out: Path, graphs: Optional[Path] = None) -> int:
    """Write a Rerun recording of one passive video: its frames, trajectory, clusters and
    topological graph with frontier nodes and labels (open it with `rerun OUT`).

    Args:
        dataset: dataset folder.
        video: the video id (as `nrns data info` and manifest.jsonl list them).
        out: the recording file to write (.rrd).
        graphs: the graph folder to take the video's graph from; None: the one folder of
            DATASET/graphs/ that has it (the recording shows no graph when none has).
    """
    from nrns.data.graphs import VideoGraph
    from nrns.data.shards import VideoDataset
    from nrns.viz.video import dataset_world, record_video

    if Path(out).suffix != ".rrd":
        raise InputError(f"{out}: a recording file must end in .rrd (out)")
    data = VideoDataset(dataset)
    clip = data.load(video)
    if graphs is None:
        found = sorted(Path(dataset).glob(f"graphs/*/{video}.npz"))
        if len(found) > 1:
            raise InputError(
                f"{Path(dataset) / 'graphs'}: {len(found)} graph folders have video {video!r} "
                f"({', '.join(str(p.parent.name) for p in found)}); choose one with --graphs"
            )
        graph_path = found[0] if found else None
    else:
        graph_path = Path(graphs) / f"{video}.npz"
        if not graph_path.is_file():
            raise GraphError(f"{graph_path}: no graph of video {video!r} in {graphs}")
    graph = VideoGraph.load(graph_path) if graph_path is not None else None
    world = dataset_world(dataset)
    navmap = None
    if world is not None:
        from nrns.sim import make_simulator

        sim = make_simulator(world)
        sim.load(clip.scene)
        navmap = sim.navigation_map()
        sim.close()
    entry = data.entry(video)
    info = [
        f"dataset: {dataset}",
        f"scene: {clip.scene}",
        f"frames: {clip.frames}, {clip.metres_walked:.1f} m walked, depth "
        f"{'yes' if clip.depth is not None else 'no'}, {entry['height']}x{entry['width']}",
        f"graph file: {graph_path or '-'}",
    ]
    written = record_video(clip, graph, navmap, info, Path(out))
    print(
        f"{written}: video {video}, {clip.frames} frames"
        + (f", graph of {graph.nodes} nodes" if graph is not None else ", no graph (run `nrns data graphs` first)")
    )
    return 0


inspect.positional = ("dataset",)
inspect.output_folder = lambda kwargs: None  # OUT is a file; the recording carries its own metadata


def info(path: Path) -> int:
    """Print what a dataset holds (videos, frames, scenes, metres walked), after reading
    every shard, and flag every broken one; the exit status is 1 when any is broken (the
    totals are then the manifest's, not verified).

    Args:
        path: dataset folder.
    """
    from nrns.data.shards import VideoDataset

    dataset = VideoDataset(path)
    broken = dataset.verify()
    entries = dataset.entries
    scenes = Counter(e["scene"] for e in entries)
    frames = sum(e["frames"] for e in entries)
    with_depth = sum(e["has_depth"] for e in entries)
    sizes = Counter((e["height"], e["width"]) for e in entries)
    print(f"dataset   {path}")
    if broken:
        print(f"verified  no: {len(broken)} of {len(entries)} shards are broken, the totals below are the manifest's")
    else:
        print(f"verified  yes: all {len(entries)} shards read back intact")
    print(f"videos    {len(entries)}")
    print(f"frames    {frames}")
    print(f"scenes    {len(scenes)}")
    print(f"metres    {sum(e.get('metres', 0.0) for e in entries):.1f}")
    print(f"depth     {with_depth} of {len(entries)} videos")
    print("sizes     " + ", ".join(f"{h}x{w} ({n})" for (h, w), n in sorted(sizes.items())))
    size = sum(e["bytes"] for e in entries)
    print(f"bytes     {size} ({size / max(frames, 1):.0f} per frame)")
    if broken:
        print(f"broken    {len(broken)} shards")
        for video_id, reason in broken.items():
            print(f"  {video_id}: {reason}")
        return 1
    print("broken    none")
    return 0


info.positional = ("path",)
