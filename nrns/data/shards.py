"""Passive-video shards: one video per file, and the one reader everything downstream uses.

A shard is an uncompressed ``.npz`` (a zip of ``.npy`` arrays, readable with ``numpy.load``
and no pickle) with fixed zip timestamps, so that the same video always gives the same
bytes. RGB frames are PNG (lossless), depth frames 16-bit PNG in millimetres. The layout is
written down in docs/data-format.md; `FORMAT_VERSION` changes when it does.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from nrns.data.npz import StoredArray, read_npz, scalar_text, stored_array, write_npz
from nrns.errors import ShardError

FORMAT_VERSION = 1
DEPTH_UNIT = 0.001  # metres per uint16 step
MAX_DEPTH = 65.535
UNKNOWN_ACTION = -1


@dataclass
class Video:
    """One passive video, decoded. ``depth`` is None for videos without depth.

    ``true_pose`` and ``odometry`` are (T, 3) planar poses ``(x, y, heading)``; the odometry is
    relative to the first frame. ``action[t]`` is the action taken after frame ``t``
    (the last one is STOP; -1 where actions are unknown, as in real-world video).
    """

    video_id: str
    scene: str
    rgb: np.ndarray
    depth: np.ndarray | None
    true_pose: np.ndarray
    odometry: np.ndarray
    action: np.ndarray
    frame_index: np.ndarray

    @property
    def frames(self) -> int:
        return len(self.frame_index)

    @property
    def metres_walked(self) -> float:
        return path_length(self.true_pose)


def path_length(poses: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(np.asarray(poses)[:, :2], axis=0), axis=1).sum())


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# ---------------------------------------------------------------------------- write


def _encode_frames(frames, encode) -> tuple[np.ndarray, np.ndarray]:
    blobs = [encode(frame) for frame in frames]
    offsets = np.zeros(len(blobs) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(b) for b in blobs])
    return np.frombuffer(b"".join(blobs), dtype=np.uint8), offsets


def _png(image: np.ndarray) -> bytes:
    ok, encoded = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise ValueError("PNG encoding failed")
    return encoded.tobytes()


def encode_rgb(rgb: np.ndarray) -> bytes:
    return _png(np.ascontiguousarray(rgb[..., ::-1]))


def encode_depth(depth: np.ndarray) -> bytes:
    millimetres = np.round(np.clip(np.nan_to_num(depth, nan=0.0), 0.0, MAX_DEPTH) / DEPTH_UNIT)
    return _png(millimetres.astype(np.uint16))


def shard_arrays(video: Video) -> dict[str, np.ndarray]:
    """The arrays of a shard, frames already PNG-encoded. Not validated: `write_shard`
    writes what it is given, the reader checks it."""
    arrays = {
        "format_version": np.array(FORMAT_VERSION, dtype=np.int32),
        "video_id": np.array(video.video_id),
        "scene": np.array(video.scene),
        "frame_index": np.asarray(video.frame_index, dtype=np.int32),
        "true_pose": np.asarray(video.true_pose, dtype=np.float64),
        "odometry": np.asarray(video.odometry, dtype=np.float64),
        "action": np.asarray(video.action, dtype=np.int8),
        "image_size": np.array(video.rgb.shape[1:3], dtype=np.int32),
    }
    arrays["rgb_png"], arrays["rgb_offsets"] = _encode_frames(video.rgb, encode_rgb)
    if video.depth is not None:
        arrays["depth_png"], arrays["depth_offsets"] = _encode_frames(video.depth, encode_depth)
    return arrays


def write_shard(path: Path, video: Video) -> dict:
    """Write ``video`` to ``path``; returns its manifest entry (without ``file``)."""
    write_npz(path, shard_arrays(video))
    return manifest_entry(path, video)


def manifest_entry(path: Path, video: Video) -> dict:
    """The manifest line of a written shard (without ``file``)."""
    height, width = video.rgb.shape[1:3]
    return {
        "video_id": video.video_id,
        "scene": video.scene,
        "frames": int(video.frames),
        "height": int(height),
        "width": int(width),
        "has_depth": video.depth is not None,
        "metres": round(video.metres_walked, 4),
        "bytes": Path(path).stat().st_size,
        "sha256": sha256_file(path),
    }


# ----------------------------------------------------------------------------- read

_REQUIRED = (
    "format_version",
    "video_id",
    "scene",
    "frame_index",
    "true_pose",
    "odometry",
    "action",
    "image_size",
    "rgb_png",
    "rgb_offsets",
)
_DTYPES = {
    "format_version": np.int32,
    "frame_index": np.int32,
    "true_pose": np.float64,
    "odometry": np.float64,
    "action": np.int8,
    "rgb_png": np.uint8,
    "rgb_offsets": np.int64,
    "depth_png": np.uint8,
    "depth_offsets": np.int64,
    "image_size": np.int32,
}


def _check_offsets(path: Path, field: str, blob_length: int, offsets: np.ndarray, frames: int) -> None:
    """``{field}_offsets`` cuts a blob of ``blob_length`` bytes into ``frames`` non-empty frames."""
    if offsets.shape != (frames + 1,) or offsets[0] != 0 or offsets[-1] != blob_length or np.any(np.diff(offsets) <= 0):
        raise ShardError(f"{path}: field {field}_offsets does not describe {frames} frames in {field}_png")


def _decode_frame(path: Path, field: str, t: int, data: np.ndarray, shape: tuple[int, ...], dtype, flags: int):
    """Frame ``t`` of ``{field}_png`` from its PNG bytes, checked to be of ``shape`` and ``dtype``."""
    try:
        image = cv2.imdecode(data, flags)
    except cv2.error:
        image = None
    if image is None:
        raise ShardError(f"{path}: field {field}_png: frame {t} is not a valid PNG")
    if image.shape != shape or image.dtype != dtype:
        raise ShardError(
            f"{path}: field {field}_png: frame {t} decodes to {image.dtype} {image.shape}, expected "
            f"{np.dtype(dtype)} {shape}"
        )
    return image


def _decode_frames(
    path: Path, field: str, arrays: dict[str, np.ndarray], shape: tuple[int, ...], dtype, flags: int
) -> np.ndarray:
    """The frames of ``{field}_png``, each checked to decode to ``shape`` and ``dtype``."""
    blob, offsets = arrays[f"{field}_png"], arrays[f"{field}_offsets"]
    if blob.ndim != 1:
        raise ShardError(f"{path}: field {field}_png must be a 1-D byte array, got shape {blob.shape}")
    _check_offsets(path, field, len(blob), offsets, shape[0])
    return np.stack(
        [
            _decode_frame(path, field, t, blob[offsets[t] : offsets[t + 1]], shape[1:], dtype, flags)
            for t in range(shape[0])
        ]
    )


@dataclass(frozen=True)
class StoredFrames:
    """The RGB frames of one shard, each read from disk and decoded when asked for
    (`frame`): what a streaming dataset holds of a video instead of its decoded frames."""

    blob: StoredArray
    offsets: np.ndarray  # (T + 1,) byte offsets of each frame's PNG in the blob
    shape: tuple[int, int, int]  # (height, width, 3)

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def frame(self, t: int) -> np.ndarray:
        """Frame ``t``, (H, W, 3) uint8 RGB, as `read_shard` decodes it."""
        data = self.blob.read(int(self.offsets[t]), int(self.offsets[t + 1]))
        image = _decode_frame(self.blob.path, "rgb", t, data, self.shape, np.uint8, cv2.IMREAD_COLOR)
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


_IMAGE_FIELDS = ("rgb_png", "rgb_offsets", "depth_png", "depth_offsets")


def _checked_arrays(
    path: Path, entry: dict | None, images: bool, listed_ns: int | None = None
) -> dict[str, np.ndarray]:
    """The shard's arrays (without the image fields unless ``images``), after the file,
    manifest (size, checksum) and per-field checks. With ``listed_ns``, when the manifest
    was last written, a shard not modified since is not hashed: its size is checked, every
    member read whole against its CRC and every frame when it is decoded, but opening a
    dataset does not read all of its frames (at the paper's scale, tens of GB per run)."""
    path = Path(path)
    if not path.is_file():
        raise ShardError(f"{path}: shard file is missing")
    if entry is not None:
        stat = path.stat()
        size = stat.st_size
        if "bytes" in entry and size != entry["bytes"]:
            raise ShardError(f"{path}: truncated or altered: {size} bytes, the manifest says {entry['bytes']}")
        modified = listed_ns is None or stat.st_mtime_ns >= listed_ns
        if "sha256" in entry and modified and sha256_file(path) != entry["sha256"]:
            raise ShardError(f"{path}: checksum mismatch: sha256 differs from the manifest's (file corrupted)")
    wanted = None if images else tuple(name for name in (*_REQUIRED, *_DTYPES) if name not in _IMAGE_FIELDS)
    arrays = read_npz(path, ShardError, wanted)
    for name in _REQUIRED:
        if name not in arrays and (images or name not in _IMAGE_FIELDS):
            raise ShardError(f"{path}: field {name} is missing")
    for name, dtype in _DTYPES.items():
        if name in arrays and arrays[name].dtype != dtype:
            raise ShardError(f"{path}: field {name} has dtype {arrays[name].dtype}, expected {np.dtype(dtype)}")
    if arrays["format_version"].shape != () or int(arrays["format_version"]) != FORMAT_VERSION:
        raise ShardError(
            f"{path}: field format_version is {arrays['format_version']}, this reader reads {FORMAT_VERSION}"
        )
    for name in ("video_id", "scene"):
        scalar_text(path, arrays, name, ShardError)
    if images and ("depth_png" in arrays) != ("depth_offsets" in arrays):
        raise ShardError(f"{path}: fields depth_png and depth_offsets come together, one is missing")
    if arrays["image_size"].shape != (2,) or (arrays["image_size"] <= 0).any():
        raise ShardError(f"{path}: field image_size must be (height, width), positive, got {arrays['image_size']}")
    frame_index = arrays["frame_index"]
    if frame_index.ndim != 1 or len(frame_index) == 0:
        raise ShardError(f"{path}: field frame_index must be a non-empty 1-D array, got shape {frame_index.shape}")
    frames = len(frame_index)
    steps = np.diff(frame_index)
    if np.any(steps <= 0):
        raise ShardError(
            f"{path}: field frame_index is not strictly increasing (at position {int(np.argmax(steps <= 0)) + 1})"
        )
    for name in ("true_pose", "odometry"):
        poses = arrays[name]
        if poses.shape != (frames, 3):
            raise ShardError(f"{path}: field {name} has shape {poses.shape}, expected ({frames}, 3)")
        bad = ~np.isfinite(poses).all(axis=1)
        if bad.any():
            raise ShardError(f"{path}: field {name}: pose of frame {int(np.argmax(bad))} is not finite")
    action = arrays["action"]
    if action.shape != (frames,) or action.min() < UNKNOWN_ACTION or action.max() > 3:
        raise ShardError(f"{path}: field action must hold {frames} values in -1..3")
    return arrays


def read_motion(path: Path, entry: dict | None = None, listed_ns: int | None = None) -> dict[str, np.ndarray]:
    """``frame_index``, ``true_pose``, ``odometry`` and ``action`` of one shard, checked as
    `read_shard` checks them (hashed only if modified since ``listed_ns``: `_checked_arrays`),
    without decoding a single image."""
    arrays = _checked_arrays(path, entry, images=False, listed_ns=listed_ns)
    if entry is not None:
        found = {
            "video_id": str(arrays["video_id"]),
            "scene": str(arrays["scene"]),
            "frames": len(arrays["frame_index"]),
        }
        _check_against_manifest(path, found, entry)
    return {name: arrays[name] for name in ("frame_index", "true_pose", "odometry", "action")}


def read_stored(
    path: Path, entry: dict | None = None, listed_ns: int | None = None
) -> tuple[dict[str, np.ndarray], StoredFrames]:
    """`read_motion` of one shard and where its RGB frames lie (`StoredFrames`), checked as
    far as can be without decoding them; each frame is checked when it is read."""
    motion = read_motion(path, entry, listed_ns)
    offsets = read_npz(path, ShardError, ("rgb_offsets", "image_size"))
    if "rgb_offsets" not in offsets or offsets["rgb_offsets"].dtype != np.int64:
        raise ShardError(f"{path}: field rgb_offsets is missing or not int64")
    blob = stored_array(path, "rgb_png", ShardError)
    if blob.dtype != np.uint8 or len(blob.shape) != 1:
        raise ShardError(f"{path}: field rgb_png must be a 1-D byte array, got {blob.dtype} {blob.shape}")
    _check_offsets(path, "rgb", blob.shape[0], offsets["rgb_offsets"], len(motion["frame_index"]))
    height, width = (int(v) for v in offsets["image_size"])
    return motion, StoredFrames(blob, offsets["rgb_offsets"], (height, width, 3))


def read_shard(path: Path, entry: dict | None = None) -> Video:
    """Decode and validate one shard; ``entry`` (its manifest line) adds the size, checksum
    and metadata checks."""
    path = Path(path)
    arrays = _checked_arrays(path, entry, images=True)
    frame_index, action = arrays["frame_index"], arrays["action"]
    frames = len(frame_index)
    height, width = (int(v) for v in arrays["image_size"])
    rgb = _decode_frames(path, "rgb", arrays, (frames, height, width, 3), np.uint8, cv2.IMREAD_COLOR)[..., ::-1]
    depth = None
    if "depth_png" in arrays:
        millimetres = _decode_frames(path, "depth", arrays, (frames, height, width), np.uint16, cv2.IMREAD_UNCHANGED)
        depth = millimetres.astype(np.float32) * np.float32(DEPTH_UNIT)
    video = Video(
        video_id=str(arrays["video_id"]),
        scene=str(arrays["scene"]),
        rgb=np.ascontiguousarray(rgb),
        depth=depth,
        true_pose=arrays["true_pose"],
        odometry=arrays["odometry"],
        action=action,
        frame_index=frame_index,
    )
    if entry is not None:
        found = {
            "video_id": video.video_id,
            "scene": video.scene,
            "frames": video.frames,
            "height": height,
            "width": width,
            "has_depth": depth is not None,
        }
        _check_against_manifest(path, found, entry)
    return video


def _check_against_manifest(path: Path, found: dict, entry: dict) -> None:
    """Each of the shard's values in ``found`` equals the manifest's, where it has one."""
    for key, value in found.items():
        if key in entry and entry[key] != value:
            raise ShardError(f"{path}: field {key} is {value!r} in the shard but {entry[key]!r} in the manifest")


# ------------------------------------------------------------------------- manifest

MANIFEST = "manifest.jsonl"
_MANIFEST_TYPES = {
    "video_id": str,
    "file": str,
    "scene": str,
    "frames": int,
    "height": int,
    "width": int,
    "has_depth": bool,
    "bytes": int,
    "sha256": str,
}


def parse_manifest_line(path: Path, number: int, line: str) -> dict:
    """One manifest entry, every field of the right type (a count is a positive integer,
    a checksum 64 hex digits)."""
    try:
        entry = json.loads(line)
    except json.JSONDecodeError as error:
        raise ShardError(f"{path}: line {number} is not valid JSON: {error}") from error
    if not isinstance(entry, dict):
        raise ShardError(f"{path}: line {number} is not a JSON object")
    for key, kind in _MANIFEST_TYPES.items():
        if key not in entry:
            raise ShardError(f"{path}: line {number}: field {key} is missing")
        value, minimum = entry[key], 0 if key == "bytes" else 1
        if kind is int and (isinstance(value, bool) or not isinstance(value, int) or value < minimum):
            raise ShardError(f"{path}: line {number}: field {key} is {value!r}, expected an integer >= {minimum}")
        if not isinstance(value, kind):
            raise ShardError(f"{path}: line {number}: field {key} is {value!r}, expected a {kind.__name__}")
    if len(entry["sha256"]) != 64 or not set(entry["sha256"]) <= set("0123456789abcdef"):
        raise ShardError(f"{path}: line {number}: field sha256 is not 64 hex digits")
    if not isinstance(entry.get("metres", 0.0), (int, float)) or isinstance(entry.get("metres"), bool):
        raise ShardError(f"{path}: line {number}: field metres is {entry['metres']!r}, expected a number")
    return entry


def read_manifest(path: Path) -> list[dict]:
    path = Path(path)
    if not path.is_file():
        raise ShardError(f"{path}: manifest is missing")
    try:
        text = path.read_text()
    except UnicodeDecodeError as error:
        raise ShardError(f"{path}: not UTF-8 text (corrupted): {error}") from error
    entries, seen = [], set()
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        entry = parse_manifest_line(path, number, line)
        if entry["video_id"] in seen:
            raise ShardError(f"{path}: line {number}: video_id {entry['video_id']} appears twice")
        seen.add(entry["video_id"])
        entries.append(entry)
    return entries


def manifest_text(entries: list[dict]) -> str:
    """Canonical manifest: one JSON object per line, sorted by video id and by key."""
    return "".join(json.dumps(e, sort_keys=True) + "\n" for e in sorted(entries, key=lambda e: e["video_id"]))


class VideoDataset:
    """A dataset folder: ``manifest.jsonl`` plus the shards it lists.

    The one reader downstream code uses; `load` validates each shard it returns.
    """

    def __init__(self, root: Path):
        self.root = Path(root)
        if not self.root.is_dir():
            raise ShardError(f"{self.root}: dataset folder does not exist")
        self.entries = read_manifest(self.root / MANIFEST)
        self._listed_ns = (self.root / MANIFEST).stat().st_mtime_ns  # shards modified since are hashed
        self._by_id = {e["video_id"]: e for e in self.entries}

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def video_ids(self) -> list[str]:
        return [e["video_id"] for e in self.entries]

    def entry(self, video_id: str) -> dict:
        if video_id not in self._by_id:
            raise ShardError(f"{self.root / MANIFEST}: no video {video_id!r}")
        return self._by_id[video_id]

    def load(self, video_id: str) -> Video:
        entry = self.entry(video_id)
        return read_shard(self.root / entry["file"], entry)

    def motion(self, video_id: str) -> dict[str, np.ndarray]:
        """Poses, odometry and actions of a video (`read_motion`): no image decoded."""
        entry = self.entry(video_id)
        return read_motion(self.root / entry["file"], entry, self._listed_ns)

    def stored(self, video_id: str) -> tuple[dict[str, np.ndarray], StoredFrames]:
        """Poses, odometry and actions of a video, and its frames to be read one at a time
        (`read_stored`): what a streaming dataset keeps of it."""
        entry = self.entry(video_id)
        return read_stored(self.root / entry["file"], entry, self._listed_ns)

    def source_change(self, video_id: str, sha256: str, derived: Path) -> str | None:
        """Why ``derived``, a file made from the video's shard when the shard's checksum was
        ``sha256`` (features, a graph), no longer matches the shard, or None: the manifest
        lists another checksum (the video was made again), or the shard is missing or of
        another size, or it was modified after ``derived`` and no longer hashes to
        ``sha256`` (it was corrupted or replaced; hashed only then, as that is slow)."""
        entry = self.entry(video_id)
        shard = self.root / entry["file"]
        if entry["sha256"] != sha256:
            return f"made from another version of video {video_id} (the manifest lists another shard checksum)"
        if not shard.is_file() or shard.stat().st_size != entry["bytes"]:
            return f"its shard {shard} is missing or no longer of the manifest's size"
        if shard.stat().st_mtime_ns > Path(derived).stat().st_mtime_ns and sha256_file(shard) != sha256:
            return f"its shard {shard} was corrupted or replaced after this file was made from it"
        return None

    def __iter__(self):
        for video_id in self.video_ids:
            yield self.load(video_id)

    def verify(self) -> dict[str, str]:
        """Every broken shard's video id and the reason; empty when all are sound."""
        broken = {}
        for video_id in self.video_ids:
            try:
                self.load(video_id)
            except ShardError as error:
                broken[video_id] = str(error)
        return broken
