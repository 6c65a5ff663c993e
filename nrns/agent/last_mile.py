"""The last-mile module (beyond the paper): where the goal image was taken, from keypoints.

Keypoints of the current view and of the goal image (SIFT or ORB, OpenCV) are matched with
Lowe's ratio test; the current view's matched keypoints are lifted to 3-D with its depth,
and PnP with RANSAC finds the goal camera's pose in the current camera's frame. That gives
the goal's distance, bearing and heading from a geometric fit, not a learned guess: the
agent drives the last metres on it and stops only where it confirms the goal is near.

Keypoints are few on the plain and tiled walls of these scenes: within 0.5 m of the goal
camera only about half the views match at all, a metre away one in ten. The dense
alignment (``dense``) needs no keypoints: it lifts a grid of the current view's pixels with
its depth and asks, for goal-camera poses on a grid around the agent (coarse to fine), how
well the goal image explains them once projected into it (normalized cross-correlation of
grey levels). The pose that explains them best is the fix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

KEYPOINTS = ("sift", "orb")
PLAIN_VARIANCE = 1.0  # grey levels squared: below it an image region shows nothing to align
CORRELATION_CHUNK = 64  # poses scored at a time: arrays of a few hundred kB stay in cache (0.73x the time of 256)


@dataclass(frozen=True)
class DenseAlignmentConfig:
    """Settings of the dense alignment of the current view with the goal image.

    Args:
        stride: every n-th pixel row and column of the current view is lifted.
        radius: metres around the agent within which goal-camera poses are tried.
        step: metres between the positions of the coarse grid (each finer level halves it).
        turn_deg: degrees between the headings of the coarse grid.
        max_turn_deg: headings of the goal camera tried, within this many degrees of the
            current one (one facing back toward the agent would see little but the floor
            between them, which any smooth image explains).
        levels: finer levels after the coarse grid, each around the best poses so far.
        keep: poses kept from one level to refine at the next.
        min_overlap: share of the lifted pixels a pose must project inside the goal image.
        min_correlation: the best pose's correlation a fix needs.
    """

    stride: int = 4
    radius: float = 3.0
    step: float = 0.25
    turn_deg: float = 15.0
    max_turn_deg: float = 90.0
    levels: int = 3
    keep: int = 8
    min_overlap: float = 0.3
    min_correlation: float = 0.8


@dataclass(frozen=True)
class LastMileConfig:
    """Settings of the keypoint-and-PnP goal fix.

    Args:
        keypoints: ``sift`` or ``orb``.
        upscale: images are enlarged by this factor before keypoints are looked for (small
            frames have few).
        contrast_threshold: SIFT's contrast threshold (lower finds more keypoints).
        ratio: Lowe's ratio test: best match distance below this share of the second best
            (matches must also be mutual nearest neighbours).
        min_inliers: RANSAC inliers a fix needs.
        reprojection_px: RANSAC's reprojection error threshold, pixels.
        max_distance: fixes farther than this many metres are not trusted.
        max_height_error: metres the goal camera may sit above or below the current one
            (both are at the sensor height): a fix outside is wrong.
        max_bearing_deg: a fix of a goal farther than ``near`` metres must place it within
            this bearing (the goal image was taken where the camera could see; tiled
            textures give fixes beside the agent).
        near: metres within which the bearing is not checked (it means little there).
        behind_heading_deg: a fix beyond ``max_bearing_deg`` is kept all the same where the
            goal camera faced within this many degrees of the current view: the agent has
            walked past where the goal image was taken, facing as it did, and sees the
            goal image's view closer up (the stop G_T gets most wrong); None: never.
        min_switch: G_T's switch probability from which keypoints are matched at all (0: at
            every expansion; higher is faster and trusts G_T to notice the goal first).
        within: a fix is looked for only where G_T places the goal within this many metres
            (None: wherever its switch reaches ``min_switch``).
        dense: align the whole view with the goal image instead of matching keypoints
            (`DenseAlignmentConfig`; the keypoint settings above are then unused, and so are
            the height and bearing checks: a goal beside or behind the agent is what it finds).
    """

    keypoints: str = "sift"
    upscale: float = 2.0
    contrast_threshold: float = 0.02
    ratio: float = 0.8
    min_inliers: int = 8
    reprojection_px: float = 3.0
    max_distance: float = 4.0
    max_height_error: float = 0.25
    max_bearing_deg: float = 70.0
    near: float = 0.35
    behind_heading_deg: Optional[float] = None
    min_switch: float = 0.0
    within: Optional[float] = None
    dense: Optional[DenseAlignmentConfig] = None

    @property
    def method(self) -> str:
        return "dense" if self.dense is not None else self.keypoints

    def asked(self, switch: float, distance: float) -> bool:
        """Whether a fix is looked for where G_T gives this switch probability and distance."""
        return switch >= self.min_switch and (self.within is None or distance <= self.within)


@dataclass(frozen=True)
class GoalFix:
    distance: float  # metres from the current pose to where the goal image was taken
    bearing: float  # radians, left positive
    heading: float  # radians: the goal camera's heading relative to the current one
    evidence: str  # what supports it, for the decision log


def camera_matrix(height: int, width: int, hfov_deg: float) -> np.ndarray:
    """Pinhole intrinsics of a camera with square pixels and this horizontal field of view
    (pixel centres at integer + 0.5, as `nrns.explorable.back_project` has them)."""
    focal = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return np.array([[focal, 0.0, width / 2.0 - 0.5], [0.0, focal, height / 2.0 - 0.5], [0.0, 0.0, 1.0]])


def goal_fix_from_pnp(rvec: np.ndarray, tvec: np.ndarray) -> tuple[float, float, float, float]:
    """(distance, bearing, heading, height offset) of the goal camera in the current body
    frame, from PnP's rotation and translation mapping current-camera points (OpenCV: x
    right, y down, z forward) to goal-camera points."""
    import cv2

    rotation, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
    centre = -rotation.T @ np.asarray(tvec, dtype=np.float64).reshape(3)
    forward, left, up = centre[2], -centre[0], -centre[1]
    axis = rotation.T @ np.array([0.0, 0.0, 1.0])  # the goal camera's optical axis
    heading = math.atan2(-axis[0], axis[2])
    return math.hypot(forward, left), math.atan2(left, forward), heading, up


def grey(rgb: np.ndarray) -> np.ndarray:
    """Grey levels of ``rgb``, lightly smoothed (3x3)."""
    import cv2

    return cv2.blur(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(np.float32), (3, 3))


def pose_grid(centre: np.ndarray, step: float, turn: float) -> np.ndarray:
    """The 27 poses (forward, left, heading) one ``step`` and one ``turn`` around ``centre``."""
    offsets = np.arange(-1, 2)
    forward, left, heading = np.meshgrid(
        centre[0] + offsets * step, centre[1] + offsets * step, centre[2] + offsets * turn, indexing="ij"
    )
    return np.stack([forward.ravel(), left.ravel(), heading.ravel()], axis=1)


def correlations(
    points: np.ndarray, values: np.ndarray, goal: np.ndarray, focal: float, poses: np.ndarray, min_overlap: float
) -> np.ndarray:
    """For each goal-camera pose (P, 3: forward, left, heading in the current body frame),
    the normalized cross-correlation between ``values`` (the grey levels of the lifted
    points, (N,)) and the goal image's where those points (N, 3: forward, left, up from the
    camera) project into it; -1 where fewer than ``min_overlap`` of them land in the image,
    or where either side is plain there (grey levels within a few steps: no evidence).
    Grey levels are centred first and the sums over the points that land are products with
    the landing mask: the projections are computed as before, the scores agree to 1e-11."""
    rows, cols = goal.shape
    a = np.asarray(values, dtype=np.float64)
    a = a - a.mean()
    goal_values = np.asarray(goal, dtype=np.float64).ravel()
    goal_values = goal_values - goal_values.mean()
    out = np.empty(len(poses), dtype=np.float64)
    height = focal * points[None, :, 2]
    for start in range(0, len(poses), CORRELATION_CHUNK):
        chunk = poses[start : start + CORRELATION_CHUNK]
        dx = points[None, :, 0] - chunk[:, 0:1]
        dy = points[None, :, 1] - chunk[:, 1:2]
        cos, sin = np.cos(chunk[:, 2:3]), np.sin(chunk[:, 2:3])
        forward, left = cos * dx + sin * dy, cos * dy - sin * dx
        ahead = forward > 0.1
        inverse = 1.0 / np.where(ahead, forward, 1.0)
        u = cols / 2.0 - focal * left * inverse
        v = rows / 2.0 - height * inverse
        inside = ahead & (u >= 0) & (u < cols) & (v >= 0) & (v < rows)
        pixel = np.where(inside, v.astype(np.int32) * cols + u.astype(np.int32), 0)
        b = np.where(inside, goal_values.take(pixel), 0.0)
        landed = inside.astype(np.float64)
        inside_count = inside.sum(axis=1)
        count = np.maximum(inside_count, 1)
        mean_a, mean_b = landed @ a / count, b.sum(axis=1) / count
        cov = b @ a / count - mean_a * mean_b
        var_a = landed @ (a * a) / count - mean_a**2
        var_b = np.einsum("ij,ij->i", b, b) / count - mean_b**2
        score = cov / np.sqrt(np.maximum(var_a * var_b, 1e-12))
        score[(inside_count < min_overlap * len(values)) | (var_a < PLAIN_VARIANCE) | (var_b < PLAIN_VARIANCE)] = -1.0
        out[start : start + len(chunk)] = score
    return out


def align_dense(
    rgb: np.ndarray, depth: np.ndarray, goal: np.ndarray, hfov_deg: float, config: DenseAlignmentConfig
) -> tuple[np.ndarray, float]:
    """The goal camera's pose (forward, left, heading) in the current body frame that best
    explains the current view's lifted pixels in ``goal`` (the goal image's grey levels at
    half size), and its correlation: a coarse grid within ``max_turn_deg`` of the current
    heading, then ``levels`` finer ones around the ``keep`` best poses of the level before."""
    from nrns.explorable import back_project

    stride = config.stride
    points = back_project(depth, hfov_deg, 0.0, stride).astype(np.float32)
    sampled = np.asarray(depth, dtype=np.float32)[::stride, ::stride]
    values = grey(rgb)[::stride, ::stride][np.isfinite(sampled) & (sampled > 0)]
    focal = (goal.shape[1] / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    reach = np.arange(-math.floor(config.radius / config.step), math.floor(config.radius / config.step) + 1)
    turn = math.radians(config.turn_deg)
    turns = np.arange(
        -math.floor(config.max_turn_deg / config.turn_deg), math.floor(config.max_turn_deg / config.turn_deg) + 1
    )
    forward, left, heading = np.meshgrid(reach * config.step, reach * config.step, turns * turn, indexing="ij")
    poses = np.stack([forward.ravel(), left.ravel(), heading.ravel()], axis=1)
    poses = poses[np.hypot(poses[:, 0], poses[:, 1]) <= config.radius + 1e-9]

    def best_of(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        scores = correlations(points, values, goal, focal, poses, config.min_overlap)
        best = np.argsort(-scores, kind="stable")[: config.keep]
        return poses[best], scores[best]

    kept, kept_scores = best_of(poses)
    step = config.step
    for _ in range(config.levels):
        step, turn = step / 2.0, turn / 2.0
        kept, kept_scores = best_of(np.concatenate([pose_grid(pose, step, turn) for pose in kept]))
    return kept[0], float(kept_scores[0])


class LastMile:
    """Goal fixes against one goal image (its keypoints, or its grey levels for the dense
    alignment, prepared once per episode)."""

    def __init__(self, config: LastMileConfig, goal_rgb: np.ndarray, hfov_deg: float):
        import cv2

        if config.keypoints not in KEYPOINTS:
            raise ValueError(f"last_mile.keypoints is {config.keypoints!r}, expected one of {', '.join(KEYPOINTS)}")
        self.config = config
        self.hfov_deg = hfov_deg
        if config.dense is not None:
            half = (goal_rgb.shape[1] // 2, goal_rgb.shape[0] // 2)
            self.goal_grey = cv2.resize(grey(goal_rgb), half, interpolation=cv2.INTER_AREA)
            return
        if config.keypoints == "sift":
            self.detector, norm = cv2.SIFT_create(contrastThreshold=config.contrast_threshold), cv2.NORM_L2
        else:
            self.detector, norm = cv2.ORB_create(nfeatures=1000), cv2.NORM_HAMMING
        self.matcher = cv2.BFMatcher(norm)
        self.camera = camera_matrix(goal_rgb.shape[0], goal_rgb.shape[1], hfov_deg)
        self.goal_points, self.goal_descriptors = self._detect(goal_rgb)

    def _detect(self, rgb: np.ndarray):
        import cv2

        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        scale = self.config.upscale
        if scale != 1.0:
            gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_LINEAR)
        keypoints, descriptors = self.detector.detectAndCompute(gray, None)
        # back to the frame's pixels: a pixel's centre is at integer + 0.5 in both
        points = (np.array([k.pt for k in keypoints], dtype=np.float64).reshape(-1, 2) + 0.5) / scale - 0.5
        return points, descriptors

    def matches(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (M, 2) of the keypoints of ``rgb`` that match the goal image's, and of
        those they match: Lowe's ratio test, and each the other's nearest neighbour."""
        none = np.zeros((0, 2)), np.zeros((0, 2))
        if self.goal_descriptors is None or len(self.goal_points) < 2:
            return none
        points, descriptors = self._detect(rgb)
        if descriptors is None or len(points) < 2:
            return none
        pairs = self.matcher.knnMatch(descriptors, self.goal_descriptors, k=2)
        back = {m.queryIdx: m.trainIdx for m in self.matcher.match(self.goal_descriptors, descriptors)}
        good = [
            m[0]
            for m in pairs
            if len(m) == 2
            and m[0].distance < self.config.ratio * m[1].distance
            and back.get(m[0].trainIdx) == m[0].queryIdx
        ]
        current = points[[m.queryIdx for m in good]].reshape(-1, 2)
        return current, self.goal_points[[m.trainIdx for m in good]].reshape(-1, 2)

    def fix(self, rgb: np.ndarray, depth: np.ndarray) -> GoalFix | None:
        """Where the goal image was taken, seen from the current view; None where too few
        keypoints match, or the fit is implausible."""
        import cv2

        config = self.config
        if config.dense is not None:
            return self._dense_fix(rgb, depth)
        current, goal = self.matches(rgb)
        if len(current) < config.min_inliers:
            return None
        rows = np.clip(np.round(current[:, 1]).astype(int), 0, depth.shape[0] - 1)
        cols = np.clip(np.round(current[:, 0]).astype(int), 0, depth.shape[1] - 1)
        z = depth[rows, cols].astype(np.float64)
        valid = np.isfinite(z) & (z > 0.05)
        if valid.sum() < config.min_inliers:
            return None
        k = self.camera
        lifted = np.stack(
            [
                (current[valid, 0] - k[0, 2]) / k[0, 0] * z[valid],
                (current[valid, 1] - k[1, 2]) / k[1, 1] * z[valid],
                z[valid],
            ],
            axis=1,
        )
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            lifted, goal[valid], k, None, reprojectionError=config.reprojection_px, iterationsCount=200
        )
        if not ok or inliers is None or len(inliers) < config.min_inliers:
            return None
        distance, bearing, heading, up = goal_fix_from_pnp(rvec, tvec)
        if distance > config.max_distance or abs(up) > config.max_height_error:
            return None
        turned = math.degrees(abs(heading))
        past_the_goal = config.behind_heading_deg is not None and turned <= config.behind_heading_deg
        if distance > config.near and abs(bearing) > math.radians(config.max_bearing_deg) and not past_the_goal:
            return None
        return GoalFix(distance, bearing, heading, f"{len(inliers)} inliers")

    def _dense_fix(self, rgb: np.ndarray, depth: np.ndarray) -> GoalFix | None:
        """The dense alignment's pose, where its correlation reaches ``min_correlation``."""
        dense = self.config.dense
        pose, correlation = align_dense(rgb, depth, self.goal_grey, self.hfov_deg, dense)
        if correlation < dense.min_correlation:
            return None
        distance, bearing = math.hypot(pose[0], pose[1]), math.atan2(pose[1], pose[0])
        return GoalFix(float(distance), float(bearing), float(pose[2]), f"correlation {correlation:.3f}")
