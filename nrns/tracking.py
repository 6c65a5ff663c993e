"""Experiment tracking with MLflow: every `nrns train fit`, `nrns eval run`, `nrns sweep`
and `nrns reproduce` is an MLflow run.

The default store is embedded, nothing to start: ``sqlite:///runs/mlflow.db`` (relative to
the working folder; ``MLFLOW_TRACKING_URI`` or ``--tracking.uri`` point elsewhere, a team's
``mlflow server`` included), with artifacts in ``mlartifacts/`` beside a SQLite file.
A run's folder keeps its run id in ``mlflow.json``: a resumed command (same folder, same
store) continues that run instead of making a new one. A command run inside another
tracked command of the same process (a sweep's rows, a reproduction's stages) is its child.
Params are the resolved config, flattened to dotted keys; tags the git commit, the command
line and the fingerprints of the data and checkpoints read. `tracked` opens its run in a
background thread: MLflow's import and store take seconds per process, which the command's
own work hides (docs/results.md, issue 13's sixth pass; `tools/bench_tracking.py`).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional
from urllib.parse import urlparse

import yaml
from jsonargparse.typing import NonNegativeInt

from nrns.runinfo import atomic_write_text, git_commit

DEFAULT_URI = "sqlite:///runs/mlflow.db"
RUN_FILE = "mlflow.json"
PARENT_TAG = "mlflow.parentRunId"
MAX_PARAM_LENGTH = 6000  # MLflow's limit on a param's value
PARAM_KEY_REFUSED = re.compile(r"[^A-Za-z0-9_\-. :/]")  # MLflow's params: alphanumerics, _ - . space : /


@dataclass(frozen=True)
class _Active:
    """A tracked command running in this process: its run as it opens (a Future of the
    `Run`, or of None), and whether its tracking is on (known before the run is open)."""

    opening: Future
    on: bool


_ACTIVE: list[_Active] = []  # innermost last


@dataclass
class TrackingConfig:
    """Where a command's MLflow run goes.

    Args:
        enabled: record the command as an MLflow run.
        uri: tracking store; None: ``MLFLOW_TRACKING_URI`` when set, else the embedded
            ``sqlite:///runs/mlflow.db``.
        experiment: MLflow experiment the run belongs to.
        recordings: recordings of failed episodes an evaluation attaches as artifacts.
    """

    enabled: bool = True
    uri: Optional[str] = None
    experiment: str = "nrns"
    recordings: NonNegativeInt = 3

    @property
    def store(self) -> str:
        return self.uri or os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_URI


def _sqlite_file(uri: str) -> Path | None:
    parsed = urlparse(uri)
    return Path(uri.removeprefix("sqlite:///")) if parsed.scheme == "sqlite" else None


def client_for(uri: str):
    """An `MlflowClient` of the store; a SQLite file's folder is made first."""
    from mlflow.tracking import MlflowClient

    database = _sqlite_file(uri)
    if database is not None:
        database.parent.mkdir(parents=True, exist_ok=True)
    return MlflowClient(tracking_uri=uri)


def experiment_id(client, uri: str, name: str) -> str:
    """The experiment ``name``, made where missing (with a SQLite store, its artifacts
    go to ``mlartifacts/`` beside the database file)."""
    found = client.get_experiment_by_name(name)
    if found is not None:
        return found.experiment_id
    database = _sqlite_file(uri)
    location = (database.parent.resolve() / "mlartifacts").as_uri() if database is not None else None
    return client.create_experiment(name, artifact_location=location)


def flatten(value, prefix: str = "") -> dict[str, str]:
    """A config as dotted keys and string values (lists as JSON), as MLflow params; a
    character MLflow refuses in a key (a sweep row's name, ``G_EA + G_T learned``) becomes ``_``."""
    if isinstance(value, dict):
        flat = {}
        for key, item in value.items():
            flat.update(flatten(item, f"{prefix}{PARAM_KEY_REFUSED.sub('_', str(key))}."))
        return flat
    text = json.dumps(value, default=str) if isinstance(value, (list, tuple)) else str(value)
    return {prefix.rstrip("."): text[:MAX_PARAM_LENGTH]}


def config_params(config_yaml: str) -> dict[str, str]:
    """The flattened params of a resolved config (its YAML)."""
    return flatten(yaml.safe_load(config_yaml) or {})


def fingerprint(path: Path | str) -> str:
    """A short content hash: a file's SHA-256, a dataset folder's manifest's, or another
    folder's listing (names and sizes); ``missing`` where there is nothing."""
    from nrns.data.shards import MANIFEST, sha256_file

    path = Path(path)
    if path.is_file():
        return sha256_file(path)[:16]
    if (path / MANIFEST).is_file():
        return sha256_file(path / MANIFEST)[:16]
    if not path.is_dir():
        return "missing"
    digest = hashlib.sha256()
    for item in sorted(p for p in path.rglob("*") if p.is_file()):
        digest.update(f"{item.relative_to(path)} {item.stat().st_size}\n".encode())
    return digest.hexdigest()[:16]


def base_tags(command: str, inputs: dict[str, Path | str | None]) -> dict[str, str]:
    """Tags of every run: the git commit, the command line, the parent run (a command inside
    another one of the same store) and ``inputs``' fingerprints (``input.<name>``)."""
    commit = git_commit()
    tags = {
        "mlflow.source.git.commit": str(commit.get("commit")),
        "git.dirty": str(commit.get("dirty")),
        "command": command[:MAX_PARAM_LENGTH],
    }
    for name, path in inputs.items():
        if path is not None:
            tags[f"input.{name}"] = f"{path} sha256:{fingerprint(path)}"
    return tags


def existing_run(path: Path, uri: str, client) -> str | None:
    """The run id the run file ``path`` names, where it is of this store and still there."""
    if not path.is_file():
        return None
    try:
        recorded = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    if recorded.get("uri") != uri:
        return None
    from mlflow.exceptions import MlflowException

    try:
        client.get_run(recorded["run_id"])
    except MlflowException:
        return None
    return recorded["run_id"]


def remember_run(path: Path, uri: str, run_id: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps({"uri": uri, "run_id": run_id}, indent=2) + "\n")


class Run:
    """An open MLflow run: params (kept as first logged: a resume logs only new keys, and a
    value it changed as the tag ``resumed.<key>``), metrics and artifacts."""

    def __init__(self, client, run_id: str, uri: str, experiment_id: str):
        self.client, self.run_id, self.uri, self.experiment_id = client, run_id, uri, experiment_id

    def log_params(self, params: dict[str, str]) -> None:
        from mlflow.entities import Param, RunTag

        logged = self.client.get_run(self.run_id).data.params
        given = {k[:250]: str(v) for k, v in params.items()}
        new = [Param(k, v) for k, v in sorted(given.items()) if k not in logged]
        changed = [RunTag(f"resumed.{k}"[:250], v) for k, v in sorted(given.items()) if logged.get(k, v) != v]
        for start in range(0, len(new), 100):
            self.client.log_batch(self.run_id, params=new[start : start + 100])
        for start in range(0, len(changed), 100):
            self.client.log_batch(self.run_id, tags=changed[start : start + 100])

    def log_metrics(self, metrics: dict[str, float], step: int = 0) -> None:
        import time

        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        rows = [Metric(k, float(v), now, step) for k, v in sorted(metrics.items())]
        for start in range(0, len(rows), 1000):
            self.client.log_batch(self.run_id, metrics=rows[start : start + 1000])

    def log_artifact(self, path: Path, folder: str | None = None) -> None:
        if Path(path).is_file():
            self.client.log_artifact(self.run_id, str(path), folder)


def _enclosing(active: list[_Active]) -> tuple[str, str, str] | None | tuple[()]:
    """(store URI, experiment id, run id) of the innermost of the ``active`` commands'
    runs, once it is open; None where its tracking is off; () outside any."""
    if not active:
        return ()
    run = active[-1].opening.result()
    return None if run is None else (run.uri, run.experiment_id, run.run_id)


def open_run(
    config: TrackingConfig | None,
    folder: Path,
    name: str,
    command: str,
    params: dict[str, str] | None = None,
    inputs: dict[str, Path | str | None] | None = None,
    run_file: str = RUN_FILE,
    active: list[_Active] | None = None,
) -> Run | None:
    """The MLflow run of the command working in ``folder``, RUNNING: the one ``folder``
    names (a resume), or a new one. Inside another tracked command of this process (the
    ``active`` ones, default those running now) it is that one's child, in its store and
    experiment (``config.uri`` aside), and off where that one's tracking is off. None when
    tracking is off."""
    folder = Path(folder)
    enclosing = _enclosing(_ACTIVE if active is None else active)
    if config is None or not config.enabled or enclosing is None:
        return None
    uri = config.uri or (enclosing[0] if enclosing else None) or config.store
    client = client_for(uri)
    inside = bool(enclosing) and enclosing[0] == uri
    experiment = enclosing[1] if inside else experiment_id(client, uri, config.experiment)
    tags = base_tags(command, inputs or {})
    if inside:
        tags[PARENT_TAG] = enclosing[2]
    run_id = existing_run(folder / run_file, uri, client)
    if run_id is None:
        run_id = client.create_run(experiment, tags=tags, run_name=name).info.run_id
        remember_run(folder / run_file, uri, run_id)
    else:
        client.update_run(run_id, status="RUNNING")
        for key, value in tags.items():
            client.set_tag(run_id, key, value)
    run = Run(client, run_id, uri, experiment)
    run.log_params(params or {})
    return run


class OpeningRun:
    """A `Run` opened by a background thread: each use waits until it is open (and raises
    what opening it raised)."""

    def __init__(self, opening: Future):
        self.opening = opening

    def __getattr__(self, name: str):
        return getattr(self.opening.result(), name)


@contextmanager
def tracked(config: TrackingConfig | None, folder: Path, name: str, command: str, **what) -> Iterator[Run | None]:
    """`open_run` for the span of a command (``what``: its params and inputs), opened in a
    background thread while the command works; commands run inside it are its children. It
    ends FINISHED, or FAILED when the command raises. None where tracking is off."""
    on = config is not None and config.enabled and (not _ACTIVE or _ACTIVE[-1].on)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="nrns-tracking") as opener:
        opening = opener.submit(open_run, config, folder, name, command, active=list(_ACTIVE), **what)
        _ACTIVE.append(_Active(opening, on))
        status = "FAILED"
        try:
            yield OpeningRun(opening) if on else None
            status = "FINISHED"
        finally:
            _ACTIVE.pop()
            run = opening.result()
            if run is not None:
                run.client.set_terminated(run.run_id, status=status)


def command_line(folder: Path) -> str:
    """The command line a run folder was written by (its ``run.json``), else this process's."""
    import sys

    try:
        return json.loads((Path(folder) / "run.json").read_text())["command_line"]
    except (OSError, ValueError, KeyError):
        return " ".join(sys.argv)
