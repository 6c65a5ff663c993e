"""Building a dataset folder of shards so that an interrupted run resumes where it stopped.

Workers write each finished shard under a temporary name and rename it; the main process
appends its manifest line to a journal (flushed and synced). A rerun removes leftover
temporary files, keeps every journaled shard that is intact, adopts shards that were
renamed into place but not yet journaled (after validating them), makes only the rest, and
finally writes the manifest sorted by video id, so that the folder equals the one an
uninterrupted run would have written. ``dataset.json`` records the settings; a rerun with
other settings is refused instead of mixing two datasets.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

from nrns.data.shards import (
    FORMAT_VERSION,
    MANIFEST,
    ShardError,
    manifest_entry,
    manifest_text,
    parse_manifest_line,
    read_manifest,
    read_shard,
)
from nrns.journal import read_journal, run_journaled
from nrns.runinfo import atomic_write_text, check_or_write_settings

JOURNAL = "manifest.partial.jsonl"
DATASET_INFO = "dataset.json"


def finished_entries(root: Path, planned: dict[str, str]) -> dict[str, dict]:
    """Manifest entries of the planned videos (id -> shard file) that are already done."""
    done: dict[str, dict] = {}
    entries = (read_manifest(root / MANIFEST) if (root / MANIFEST).exists() else []) + read_journal(
        root / JOURNAL, parse_manifest_line
    )
    for entry in entries:
        shard = root / entry["file"]
        if (
            planned.get(entry["video_id"]) == entry["file"]
            and shard.is_file()
            and shard.stat().st_size == entry["bytes"]
        ):
            done[entry["video_id"]] = entry
    for video_id, file in planned.items():
        shard = root / file
        if video_id not in done and shard.is_file():
            try:
                video = read_shard(shard)
            except ShardError:
                continue
            if video.video_id == video_id:
                done[video_id] = {"file": file, **manifest_entry(shard, video)}
    return done


def check_dataset_settings(root: Path, settings: dict) -> None:
    """``dataset.json`` records the settings of a dataset; other ones are refused."""
    check_or_write_settings(
        Path(root) / DATASET_INFO, {"format_version": FORMAT_VERSION, "settings": settings}, "a dataset"
    )


def remove_temporaries(root: Path) -> None:
    for tmp in root.rglob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def build_dataset(
    root: Path,
    settings: dict,
    planned: dict[str, str],
    make: Callable[[str], dict],
    workers: int | None,
    initializer: Callable | None = None,
    initargs: Sequence = (),
    progress: bool = True,
    desc: str = "videos",
) -> list[dict]:
    """Make every planned video that is not done yet and write the manifest.

    ``make(video_id)`` runs in a worker (after ``initializer(*initargs)``), writes the shard
    at ``root / planned[video_id]`` and returns its manifest entry. ``workers`` None uses
    every core.
    """
    from tqdm import tqdm

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    check_dataset_settings(root, settings)
    remove_temporaries(root)
    done = finished_entries(root, planned)
    pending = [video_id for video_id in planned if video_id not in done]
    journal_path = root / JOURNAL
    atomic_write_text(journal_path, manifest_text(list(done.values())))
    bar = tqdm(total=len(planned), initial=len(done), unit="video", disable=not progress, desc=f"{desc} -> {root}")

    def finished(entry: dict) -> None:
        done[entry["video_id"]] = entry
        bar.update(1)
        bar.set_postfix(frames=sum(e["frames"] for e in done.values()))

    run_journaled(journal_path, pending, make, workers, initializer, initargs, finished)
    bar.close()
    entries = sorted(done.values(), key=lambda e: e["video_id"])
    atomic_write_text(root / MANIFEST, manifest_text(entries))
    journal_path.unlink(missing_ok=True)
    return entries
