"""Long jobs whose results land one JSON line at a time, so that a killed job loses at most
the items in flight: each item runs in this process or in a pool of spawned workers, and its
record is appended to the journal and synced as soon as it comes back."""

from __future__ import annotations

import json
import multiprocessing
import os
from pathlib import Path
from typing import Callable, Iterable, Sequence


def run_journaled(
    journal: Path,
    pending: Sequence,
    work: Callable,
    workers: int | None,
    initializer: Callable | None = None,
    initargs: Iterable = (),
    on_record: Callable[[dict], None] | None = None,
) -> None:
    """``work(item)`` (a picklable function, run after ``initializer(*initargs)``) for every
    pending item; each record it returns is appended to ``journal``, then passed to
    ``on_record``. ``workers`` None uses every core."""
    workers = max(1, min(workers or os.cpu_count() or 1, len(pending) or 1))
    with open(journal, "a") as handle:

        def finish(record: dict) -> None:
            handle.write(json.dumps(record, sort_keys=True) + "\n")
            handle.flush()
            os.fsync(handle.fileno())
            if on_record is not None:
                on_record(record)

        if workers == 1:
            if pending and initializer is not None:
                initializer(*initargs)
            for item in pending:
                finish(work(item))
        elif pending:
            with multiprocessing.get_context("spawn").Pool(workers, initializer=initializer, initargs=tuple(initargs)) as pool:
                for record in pool.imap_unordered(work, pending, chunksize=1):
                    finish(record)
