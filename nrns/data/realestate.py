"""RealEstate10K import: real-world video ("videos in the wild") into the shard format.

A RealEstate10K camera file has the clip's video URL on its first line, then one line per
frame: ``timestamp_us fx fy cx cy k1 k2`` and the 12 numbers of the 3x4 world-to-camera
matrix ``[R | t]``, row-major, in OpenCV camera axes (x right, y down, z forward), from
SLAM (so the scale is arbitrary and the world axes are not gravity-aligned).

We take gravity "up" as the mean of the cameras' up directions (real-estate footage is
shot level), put the first camera at the origin facing ``+x``, and read planar poses
``(x, y, heading)`` off the camera centres and forward axes, times ``scale`` (metres per
SLAM unit). Odometry is the same pose, relative to the first frame. Depth is absent and
actions are unknown (-1).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from jsonargparse.typing import PositiveFloat, PositiveInt

from nrns.data.builder import build_dataset
from nrns.data.shards import UNKNOWN_ACTION, Video, write_shard
from nrns.errors import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
VIDEO_SUFFIXES = (".mp4", ".mkv", ".webm", ".avi", ".mov")


@dataclass
class RealEstateImportConfig:
    """Where the clips are and how to convert them.

    Args:
        cameras: folder of RealEstate10K camera files (``<clip>.txt``).
        frames: folder with, per clip, a sub-folder of frames named by timestamp
            (``<clip>/<timestamp_us>.png`` or ``.jpg``) or a video file (``<clip>.mp4``).
        height: rows of the imported frames.
        width: columns of the imported frames (frames are centre-cropped to this aspect).
        scale: metres per SLAM unit.
        stride: keep every ``stride``-th camera line.
    """

    cameras: Path = Path("data/realestate10k/cameras")
    frames: Path = Path("data/realestate10k/frames")
    height: PositiveInt = 120
    width: PositiveInt = 160
    scale: PositiveFloat = 1.0
    stride: PositiveInt = 1


@dataclass(frozen=True)
class CameraTrack:
    clip: str
    timestamps: np.ndarray  # (T,) int64 microseconds
    world_to_camera: np.ndarray  # (T, 3, 4)


def read_camera_file(path: Path) -> CameraTrack:
    """Parse one camera file; errors name the file and the line."""
    path = Path(path)
    try:
        lines = [line for line in path.read_text().splitlines() if line.strip()]
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: not a readable text camera file ({error})") from error
    if len(lines) < 3:
        raise InputError(f"{path}: expected a URL line and at least two camera lines, found {len(lines)} lines")
    timestamps, matrices = [], []
    for number, line in enumerate(lines[1:], start=2):
        fields = line.split()
        if len(fields) != 19:
            raise InputError(
                f"{path}: line {number}: expected 19 numbers (timestamp, 6 intrinsics, 12 pose), got {len(fields)}"
            )
        try:
            timestamp = int(fields[0])
            values = np.array([float(v) for v in fields[7:]], dtype=np.float64)
        except ValueError as error:
            raise InputError(f"{path}: line {number}: {error}") from error
        if not np.isfinite(values).all():
            raise InputError(f"{path}: line {number}: pose is not finite")
        timestamps.append(timestamp)
        matrices.append(values.reshape(3, 4))
    timestamps = np.array(timestamps, dtype=np.int64)
    if np.any(np.diff(timestamps) <= 0):
        raise InputError(f"{path}: timestamps are not strictly increasing")
    return CameraTrack(path.stem, timestamps, np.stack(matrices))


def planar_trajectory(world_to_camera: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """(T, 3) planar poses of the cameras in a gravity-aligned frame whose origin is the
    first camera, facing ``+x``."""
    rotations = world_to_camera[:, :, :3]
    translations = world_to_camera[:, :, 3]
    centres = -np.einsum("tji,tj->ti", rotations, translations)
    forward = rotations[:, 2, :]
    up = -rotations[:, 1, :].mean(axis=0)
    if np.linalg.norm(up) < 1e-6:
        raise InputError("cannot find the up direction: the cameras' up axes cancel out")
    up /= np.linalg.norm(up)
    x_axis = forward[0] - up * (forward[0] @ up)
    if np.linalg.norm(x_axis) < 1e-6:
        raise InputError("the first camera looks straight up or down; no heading can be defined")
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(up, x_axis)
    offsets = (centres - centres[0]) * scale
    xs, ys = offsets @ x_axis, offsets @ y_axis
    headings = np.arctan2(forward @ y_axis, forward @ x_axis)
    return np.stack([xs, ys, headings], axis=1)


def centre_crop_resize(image: np.ndarray, height: int, width: int) -> np.ndarray:
    rows, cols = image.shape[:2]
    target = width / height
    if cols / rows > target:
        keep = int(round(rows * target))
        start = (cols - keep) // 2
        image = image[:, start : start + keep]
    else:
        keep = int(round(cols / target))
        start = (rows - keep) // 2
        image = image[start : start + keep]
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)


def _frames_from_folder(folder: Path, timestamps: np.ndarray) -> list[np.ndarray]:
    by_stamp = {}
    for path in folder.iterdir():
        if path.suffix.lower() in IMAGE_SUFFIXES and path.stem.isdigit():
            by_stamp[int(path.stem)] = path
    images = []
    for stamp in timestamps:
        if int(stamp) not in by_stamp:
            raise InputError(f"{folder}: no frame named {stamp} (.png or .jpg) for camera timestamp {stamp}")
        image = cv2.imread(str(by_stamp[int(stamp)]), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(f"{by_stamp[int(stamp)]}: not a readable image")
        images.append(image[..., ::-1])
    return images


def _frames_from_video(path: Path, timestamps: np.ndarray) -> list[np.ndarray]:
    """Frames nearest each camera timestamp, with the video's first frame taken as the
    clip's first timestamp."""
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise InputError(f"{path}: OpenCV cannot open this video")
    fps = capture.get(cv2.CAP_PROP_FPS) or 30.0
    wanted = (timestamps - timestamps[0]) / 1e6
    decoded_times, images = [], []
    index = 0
    while True:
        ok, image = capture.read()
        if not ok:
            break
        time_s = index / fps
        index += 1
        if time_s > wanted[-1] + 1.0 / fps:
            break
        decoded_times.append(time_s)
        images.append(image[..., ::-1])
    capture.release()
    if not images:
        raise InputError(f"{path}: no frames decoded")
    decoded_times = np.array(decoded_times)
    picked = []
    for t in wanted:
        nearest = int(np.argmin(np.abs(decoded_times - t)))
        if abs(decoded_times[nearest] - t) > 1.0 / fps:
            raise InputError(
                f"{path}: no frame within one frame interval of {t:.3f} s (video has {len(images)} frames at "
                f"{fps:g} fps)"
            )
        picked.append(images[nearest])
    return picked


def clip_frames(frames_root: Path, clip: str, timestamps: np.ndarray) -> list[np.ndarray]:
    folder = frames_root / clip
    if folder.is_dir():
        return _frames_from_folder(folder, timestamps)
    for suffix in VIDEO_SUFFIXES:
        video = frames_root / f"{clip}{suffix}"
        if video.is_file():
            return _frames_from_video(video, timestamps)
    raise InputError(f"{frames_root}: no frame folder {clip}/ and no video {clip}.mp4 (or .mkv, .webm, .avi, .mov)")


def import_clip(camera_file: Path, config: RealEstateImportConfig) -> Video:
    track = read_camera_file(camera_file)
    keep = slice(None, None, config.stride)
    timestamps, matrices = track.timestamps[keep], track.world_to_camera[keep]
    if len(timestamps) < 2:
        raise InputError(f"{camera_file}: fewer than two frames after stride {config.stride}")
    try:
        poses = planar_trajectory(matrices, config.scale)
    except InputError as error:
        raise InputError(f"{camera_file}: {error}") from error
    images = [
        centre_crop_resize(i, config.height, config.width) for i in clip_frames(config.frames, track.clip, timestamps)
    ]
    actions = np.full(len(images), UNKNOWN_ACTION, dtype=np.int8)
    return Video(
        video_id=f"re10k_{track.clip}",
        scene=f"re10k_{track.clip}",
        rgb=np.stack(images),
        depth=None,
        true_pose=poses,
        odometry=poses.copy(),
        action=actions,
        frame_index=np.arange(0, len(track.timestamps), config.stride, dtype=np.int32)[: len(images)],
    )


_import: dict = {}


def _init_import(config: RealEstateImportConfig, root: str) -> None:
    _import.update(config=config, root=Path(root))


def _import_one(video_id: str) -> dict:
    config, root = _import["config"], _import["root"]
    clip = video_id.removeprefix("re10k_")
    video = import_clip(config.cameras / f"{clip}.txt", config)
    path = root / f"videos/re10k/{clip}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    return {"file": f"videos/re10k/{clip}.npz", **write_shard(path, video)}


def import_settings(config: RealEstateImportConfig) -> dict:
    """What an imported dataset's ``dataset.json`` remembers."""
    return {
        "realestate10k": {
            "height": config.height,
            "width": config.width,
            "scale": config.scale,
            "stride": config.stride,
        }
    }


def source_clips(config: RealEstateImportConfig) -> list[str]:
    """The clips of the source folders (one per camera file); `InputError` when a folder is
    missing or holds no camera file."""
    if not config.cameras.is_dir():
        raise InputError(f"{config.cameras}: camera folder does not exist (source.cameras)")
    if not config.frames.is_dir():
        raise InputError(f"{config.frames}: frames folder does not exist (source.frames)")
    clips = sorted(p.stem for p in config.cameras.glob("*.txt"))
    if not clips:
        raise InputError(f"{config.cameras}: no camera files (*.txt) (source.cameras)")
    return clips


def import_realestate(
    config: RealEstateImportConfig, out: Path, workers: int | None = None, progress: bool = True
) -> list[dict]:
    """Import every camera file under ``config.cameras`` into the dataset ``out``."""
    clips = source_clips(config)
    planned = {f"re10k_{clip}": f"videos/re10k/{clip}.npz" for clip in clips}
    return build_dataset(
        Path(out),
        import_settings(config),
        planned,
        _import_one,
        workers,
        initializer=_init_import,
        initargs=(config, str(out)),
        progress=progress,
        desc="realestate10k",
    )
