"""Long jobs whose results land one JSON line at a time, so that a killed job loses at most
the items in flight: each item runs in this process or in a pool of spawned workers, and its
record is appended to the journal and synced as soon as it comes back. Reading a journal
back forgives only what a kill can do: a last line cut short."""

from __future__ import annotations

import json
import multiprocessing
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

from nrns.errors import ConfigError, InputError, RunFolderError


@dataclass(frozen=True)
class Shard:
    """Shard ``index`` of ``count`` (1-based) of a job's items (`--shard K/N`): every
    count-th item from the index-th on, in the job's own order, so that shards run apart
    (other processes or machines, on shared storage) into one folder, each journaled on its
    own."""

    index: int
    count: int

    @classmethod
    def parse(cls, text: str | None, key: str = "shard") -> "Shard | None":
        """``K/N`` (``--shard 2/4``), or None."""
        if text is None:
            return None
        try:
            index, count = (int(part) for part in str(text).split("/"))
        except ValueError:
            index = count = 0
        if not 1 <= index <= count:
            raise ConfigError(f"{key} is {text!r}, expected K/N with 1 <= K <= N (--{key} 2/4)")
        return cls(index, count)

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    @property
    def tag(self) -> str:
        """``K-of-N``, for file names."""
        return f"{self.index}-of-{self.count}"

    def of(self, items: Sequence) -> list:
        return list(items)[self.index - 1 :: self.count]

    def siblings(self) -> list["Shard"]:
        """Every shard of the job, this one included."""
        return [Shard(index, self.count) for index in range(1, self.count + 1)]


def read_journal(path: Path, parse: Callable[[Path, int, str], dict]) -> list[dict]:
    """The records of a journal, each line through ``parse(path, number, line)`` (which
    raises an `InputError` for a bad one). A last line without its newline that does not
    parse was cut short by a kill and is dropped (its item runs again); a bad line anywhere
    else is damage, refused with a `RunFolderError` naming the file and line, and nothing
    is rewritten."""
    path = Path(path)
    if not path.exists():
        return []
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise RunFolderError(
            f"{path}: not readable UTF-8 text ({error}); the journal is damaged: remove it to start over"
        ) from error
    lines = text.splitlines()
    records = []
    for number, line in enumerate(lines, start=1):
        try:
            records.append(parse(path, number, line))
        except InputError as error:
            if number == len(lines) and not text.endswith("\n"):
                break
            raise RunFolderError(
                f"{error}; the journal is damaged there (a kill only cuts the last line short): fix or remove "
                "that line, or use another output folder"
            ) from error
    return records


def run_journaled(
    journal: Path,
    pending: Sequence,
    work: Callable,
    workers: int | None,
    initializer: Callable | None = None,
    initargs: Iterable = (),
    on_record: Callable[[dict], None] | None = None,
    batches: bool = False,
) -> None:
    """``work(item)`` (a picklable function, run after ``initializer(*initargs)``) for every
    pending item; each record it returns (with ``batches``, each of the list it returns) is
    appended to ``journal``, then passed to ``on_record``. ``workers`` None uses every core."""
    workers = max(1, min(workers or os.cpu_count() or 1, len(pending) or 1))
    try:
        handle = open(journal, "a")
    except OSError as error:
        raise RunFolderError(f"{journal}: cannot write: {error.strerror or error}") from error
    with handle:

        def finish(result) -> None:
            for record in result if batches else [result]:
                journal_one(record)

        def journal_one(record: dict) -> None:
            try:
                handle.write(json.dumps(record, sort_keys=True) + "\n")
                handle.flush()
                os.fsync(handle.fileno())
            except OSError as error:
                raise RunFolderError(f"{journal}: cannot write: {error.strerror or error}") from error
            if on_record is not None:
                on_record(record)

        if workers == 1:
            if pending and initializer is not None:
                initializer(*initargs)
            for item in pending:
                finish(work(item))
        elif pending:
            with multiprocessing.get_context("spawn").Pool(
                workers, initializer=initializer, initargs=tuple(initargs)
            ) as pool:
                for record in pool.imap_unordered(work, pending, chunksize=1):
                    finish(record)
