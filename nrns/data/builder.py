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

import sys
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
from nrns.journal import Shard, read_journal, run_journaled
from nrns.runinfo import atomic_write_text, check_or_write_settings

JOURNAL = "manifest.partial.jsonl"
DATASET_INFO = "dataset.json"


def finished_entries(root: Path, planned: dict[str, str], journals: Sequence[Path] = ()) -> dict[str, dict]:
    """Manifest entries of the planned videos (id -> shard file) that are already done, from
    the manifest, the ``journals`` (default: the run's own) and the shard files themselves."""
    done: dict[str, dict] = {}
    entries = read_manifest(root / MANIFEST) if (root / MANIFEST).exists() else []
    for journal in journals or [root / JOURNAL]:
        entries += read_journal(journal, parse_manifest_line)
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


def remove_temporaries(root: Path, files: Sequence[Path] | None = None) -> None:
    """Temporary files a killed run left in ``root``; with ``files``, only those of them
    (other shards may be writing theirs)."""
    if files is None:
        leftovers = list(root.rglob(".*.tmp"))
    else:
        leftovers = [tmp for file in files for tmp in Path(file).parent.glob(f".{Path(file).name}.*.tmp")]
    for tmp in leftovers:
        tmp.unlink(missing_ok=True)


def journal_of(root: Path, shard: Shard | None) -> Path:
    """The manifest journal of a run, or of one shard of it."""
    return root / (JOURNAL if shard is None else f"manifest.partial-{shard.tag}.jsonl")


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
    shard: Shard | None = None,
) -> list[dict]:
    """Make every planned video that is not done yet and write the manifest.

    ``make(video_id)`` runs in a worker (after ``initializer(*initargs)``), writes the shard
    at ``root / planned[video_id]`` and returns its manifest entry. ``workers`` None uses
    every core. With ``shard``, only that shard's videos are made (journaled apart), and the
    shard that finds every planned video done writes the manifest; returns its own entries
    before that.
    """
    from tqdm import tqdm

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    check_dataset_settings(root, settings)
    everything, planned = planned, planned if shard is None else dict((v, planned[v]) for v in shard.of(planned))
    remove_temporaries(root, None if shard is None else [root / file for file in planned.values()])
    journal_path = journal_of(root, shard)
    done = finished_entries(root, planned, [journal_path])
    pending = [video_id for video_id in planned if video_id not in done]
    atomic_write_text(journal_path, manifest_text(list(done.values())))
    bar = tqdm(total=len(planned), initial=len(done), unit="video", disable=not progress, desc=f"{desc} -> {root}")

    def finished(entry: dict) -> None:
        done[entry["video_id"]] = entry
        bar.update(1)
        bar.set_postfix(frames=sum(e["frames"] for e in done.values()))

    run_journaled(journal_path, pending, make, workers, initializer, initargs, finished)
    bar.close()
    journals = [journal_path] if shard is None else [journal_of(root, s) for s in shard.siblings()]
    if shard is not None:
        done = finished_entries(root, everything, journals)
        if len(done) < len(everything):
            print(f"{root}: {len(done)} of {len(everything)} videos made over {shard.count} shards; the manifest "
                  "follows the last shard", file=sys.stderr)  # fmt: skip
            return sorted((done[v] for v in planned), key=lambda e: e["video_id"])
    entries = sorted(done.values(), key=lambda e: e["video_id"])
    atomic_write_text(root / MANIFEST, manifest_text(entries))
    for journal in journals:
        journal.unlink(missing_ok=True)
    return entries
