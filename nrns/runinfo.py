"""What every run writes into its output folder so that the folder explains itself later
(the resolved config, the versions of the packages that matter, the git commit), how every
file of nrns is written (atomically), and how a folder that resumes remembers the settings
that change its results."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

from nrns.errors import RunFolderError

PACKAGES = (
    "nrns",
    "torch",
    "torchvision",
    "lightning",
    "torch-geometric",
    "jsonargparse",
    "omegaconf",
    "rerun-sdk",
    "miniworld",
    "numpy",
    "scipy",
    "scikit-learn",
    "scikit-fmm",
    "opencv-python-headless",
)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write through a temporary file (``.NAME.*.tmp``) in the same folder and rename, so a
    crash never leaves a half-written file behind; a folder that cannot be written (no
    permission, read-only, full) is a `RunFolderError` naming the file."""
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as error:
        raise RunFolderError(f"{path}: cannot write: {error.strerror or error}") from error
    finally:
        if tmp is not None and Path(tmp).exists():
            Path(tmp).unlink()


def package_versions() -> dict[str, str | None]:
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def git_commit() -> dict[str, object]:
    """Commit of the source tree the package runs from, and whether it had local changes."""
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": bool(dirty)}


def run_info(**extra) -> dict:
    """What run.json holds: the command line, time, Python, platform, git commit and
    package versions, plus ``extra``."""
    return {
        **extra,
        "argv": sys.argv,
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "git": git_commit(),
        "packages": package_versions(),
    }


def write_run_info(out_dir: Path, command: str, config_yaml: str, command_line: str | None = None) -> None:
    """``config.yaml`` and ``run.json`` of a command's folder (``command``: its name;
    ``command_line``: its arguments as given)."""
    out_dir = Path(out_dir)
    atomic_write_text(out_dir / "config.yaml", config_yaml)
    info = run_info(command=command, command_line=command_line or command)
    atomic_write_text(out_dir / "run.json", json.dumps(info, indent=2) + "\n")


def first_difference(a, b, prefix: str = "") -> tuple[str, object, object]:
    """The dotted key of the first setting where ``a`` and ``b`` differ, and its two values."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                return first_difference(a.get(key), b.get(key), f"{prefix}.{key}" if prefix else key)
    return prefix or "the whole file", a, b


def check_settings(path: Path, settings: dict, what: str) -> None:
    """Refuse (`RunFolderError`) a folder whose ``path`` (JSON) records ``what`` made with
    settings other than ``settings``; writes nothing."""
    path = Path(path)
    if not path.exists():
        return
    try:
        existing = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise RunFolderError(
            f"{path}: not readable JSON ({error}); it records the settings of the {what} in this folder"
        ) from error
    wanted = json.loads(json.dumps(settings, default=str))
    if existing != wanted:
        key, before, now = first_difference(existing, wanted)
        values = (
            f": {json.dumps(before)} there, {json.dumps(now)} now"
            if not isinstance(before, dict) and not isinstance(now, dict)
            else ""
        )
        raise RunFolderError(
            f"{path}: this folder holds {what} made with other settings ({key} differs{values}); use another "
            "output folder or the same config"
        )


def check_or_write_settings(path: Path, settings: dict, what: str) -> None:
    """Remember in ``path`` (JSON) the settings that change a folder's results, or refuse
    (`check_settings`) when the folder already holds ``what`` made with other ones: a resume
    never mixes two runs."""
    check_settings(path, settings, what)
    if not Path(path).exists():
        atomic_write_text(path, json.dumps(settings, default=str, indent=2, sort_keys=True) + "\n")
