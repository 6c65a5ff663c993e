"""`nrns data ...` commands."""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path
from typing import Optional

from jsonargparse.typing import PositiveInt

from nrns.data.graphs import GraphConfig
from nrns.data.realestate import RealEstateImportConfig
from nrns.data.videos import VideoGenerationConfig
from nrns.models.encoder import EncoderConfig
from nrns.sim.config import WorldConfig


def videos(
    world: WorldConfig = WorldConfig(),
    videos: VideoGenerationConfig = VideoGenerationConfig(),
    out: Path = Path("runs/data/videos"),
    workers: Optional[PositiveInt] = None,
) -> None:
    """Generate a passive video dataset (resumable: rerun the same command to finish it).

    Args:
        world: the world the videos are recorded in (noise settings included).
        videos: how many videos, where, and with how many points.
        out: dataset folder.
        workers: worker processes; None uses every core.
    """
    from nrns.data.videos import generate_videos

    entries = generate_videos(world, videos, out, workers=workers)
    frames = sum(e["frames"] for e in entries)
    print(f"{out}: {len(entries)} videos, {frames} frames")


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


def graphs(dataset: Path = Path("runs/data/apartment_videos"), encoder: EncoderConfig = EncoderConfig(), graph: GraphConfig = GraphConfig()) -> None:
    """Build a topological graph per video (features cached beside the dataset first) into
    DATASET/graphs/<encoder key>/; resumable.

    Args:
        dataset: dataset folder.
        encoder: the image encoder whose features the graphs carry.
        graph: clustering, frontier and merging settings.
    """
    from nrns.data.graphs import build_graphs

    folder = build_graphs(dataset, encoder, graph)
    print(f"graphs in {folder}")


def _graphs_folder(kwargs: dict) -> Path:
    from nrns.data.graphs import graphs_dir
    from nrns.models.encoder import encoder_key

    return graphs_dir(kwargs["dataset"], encoder_key(kwargs["encoder"]))


graphs.output_folder = _graphs_folder


def info(path: Path) -> int:
    """Print what a dataset holds (videos, frames, scenes, metres walked) and flag every
    broken shard; the exit status is 1 when any is broken.

    Args:
        path: dataset folder.
    """
    from nrns.data.shards import ShardError, VideoDataset

    try:
        dataset = VideoDataset(path)
    except ShardError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    entries = dataset.entries
    scenes = Counter(e["scene"] for e in entries)
    frames = sum(e["frames"] for e in entries)
    with_depth = sum(e["has_depth"] for e in entries)
    sizes = Counter((e["height"], e["width"]) for e in entries)
    print(f"dataset   {path}")
    print(f"videos    {len(entries)}")
    print(f"frames    {frames}")
    print(f"scenes    {len(scenes)}")
    print(f"metres    {sum(e.get('metres', 0.0) for e in entries):.1f}")
    print(f"depth     {with_depth} of {len(entries)} videos")
    print("sizes     " + ", ".join(f"{h}x{w} ({n})" for (h, w), n in sorted(sizes.items())))
    size = sum(e["bytes"] for e in entries)
    print(f"bytes     {size} ({size / max(frames, 1):.0f} per frame)")
    broken = dataset.verify()
    if broken:
        print(f"broken    {len(broken)} shards")
        for video_id, reason in broken.items():
            print(f"  {video_id}: {reason}")
        return 1
    print("broken    none")
    return 0


info.positional = ("path",)
