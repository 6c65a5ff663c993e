"""The last-mile module (beyond the paper): where the goal image was taken, from keypoints.

Keypoints of the current view and of the goal image (SIFT or ORB, OpenCV) are matched with
Lowe's ratio test; the current view's matched keypoints are lifted to 3-D with its depth,
and PnP with RANSAC finds the goal camera's pose in the current camera's frame. That gives
the goal's distance, bearing and heading from a geometric fit, not a learned guess: the
agent drives the last metres on it and stops only where it confirms the goal is near.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

KEYPOINTS = ("sift", "orb")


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


@dataclass(frozen=True)
class GoalFix:
    distance: float  # metres from the current pose to where the goal image was taken
    bearing: float  # radians, left positive
    heading: float  # radians: the goal camera's heading relative to the current one
    inliers: int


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


class LastMile:
    """Goal fixes against one goal image (its keypoints found once per episode)."""

    def __init__(self, config: LastMileConfig, goal_rgb: np.ndarray, hfov_deg: float):
        import cv2

        if config.keypoints not in KEYPOINTS:
            raise ValueError(f"last_mile.keypoints is {config.keypoints!r}, expected one of {', '.join(KEYPOINTS)}")
        self.config = config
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

    def fix(self, rgb: np.ndarray, depth: np.ndarray) -> GoalFix | None:
        """Where the goal image was taken, seen from the current view; None where too few
        keypoints match, or the fit is implausible."""
        import cv2

        config = self.config
        if self.goal_descriptors is None or len(self.goal_points) < config.min_inliers:
            return None
        points, descriptors = self._detect(rgb)
        if descriptors is None or len(points) < config.min_inliers:
            return None
        pairs = self.matcher.knnMatch(descriptors, self.goal_descriptors, k=2)
        back = {m.queryIdx: m.trainIdx for m in self.matcher.match(self.goal_descriptors, descriptors)}
        good = [  # Lowe's ratio test, and each the other's nearest neighbour
            m[0]
            for m in pairs
            if len(m) == 2 and m[0].distance < config.ratio * m[1].distance and back.get(m[0].trainIdx) == m[0].queryIdx
        ]
        if len(good) < config.min_inliers:
            return None
        current = points[[m.queryIdx for m in good]]
        goal = self.goal_points[[m.trainIdx for m in good]]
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
        return GoalFix(distance, bearing, heading, len(inliers))
