"""What every run writes into its output folder so that the folder explains itself later:
the resolved config, the versions of the packages that matter, and the git commit."""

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

PACKAGES = (
    "nrns", "torch", "torchvision", "lightning", "torch-geometric", "jsonargparse", "omegaconf",
    "rerun-sdk", "miniworld", "numpy", "scipy", "scikit-learn", "scikit-fmm", "opencv-python-headless",
)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write through a temporary file (``.NAME.*.tmp``) in the same folder and rename, so a
    crash never leaves a half-written file behind."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True, text=True, check=True).stdout.strip()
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


def write_run_info(out_dir: Path, command: str, config_yaml: str) -> None:
    out_dir = Path(out_dir)
    atomic_write_text(out_dir / "config.yaml", config_yaml)
    atomic_write_text(out_dir / "run.json", json.dumps(run_info(command=command), indent=2) + "\n")
