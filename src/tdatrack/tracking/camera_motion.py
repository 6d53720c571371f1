"""Camera-motion compensation for UAV tracking: the global motion between two frames.

A drone camera pans, yaws, climbs and is jerked by gusts; in the image the target then
jumps by more than a Siamese tracker's search region and its cosine window allow. Before
each search crop, :class:`CameraMotion` estimates the frame-to-frame motion of the
background as a similarity transform (rotation, uniform scale, translation) and the
tracker moves its previous box with it, so that the search is centred where the camera
has put the target and only the target's own motion is left to the network.

The estimate: corners of the previous frame outside the target's neighbourhood, tracked
into the current one by pyramidal Lucas-Kanade, a similarity fitted by RANSAC. Both frames
are shrunk to ``work_size`` pixels on their longer side first (noise at night, speed).
Too few corners, too few inliers or an implausible transform give no estimate (``None``):
the tracker then does what it does without compensation. A camera that follows its target
moves the background and not the target; ``track.camera_motion_check`` makes the tracker
search at the unmoved box as well and keep whichever search finds the target clearly better.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


class CameraMotion:
    """Frame-to-frame similarity of the background, in full-image pixel coordinates."""

    def __init__(self, work_size: int = 320, max_corners: int = 200, exclude: float = 2.0,
                 min_inliers: int = 12, min_inlier_ratio: float = 0.3, ransac_px: float = 1.5,
                 max_scale_change: float = 0.15, max_rotation: float = 0.35):
        self.work_size = int(work_size)
        self.max_corners = int(max_corners)
        self.exclude = float(exclude)  # target box grown by this factor is left out of the corners
        self.min_inliers = int(min_inliers)
        self.min_inlier_ratio = float(min_inlier_ratio)
        self.ransac_px = float(ransac_px)  # inlier threshold in work-size pixels
        self.max_scale_change = float(max_scale_change)
        self.max_rotation = float(max_rotation)  # radians between consecutive frames
        self.prev: np.ndarray | None = None
        self.factor = 1.0

    def _grey(self, image: np.ndarray) -> np.ndarray:
        g = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        h, w = g.shape[:2]
        self.factor = min(1.0, self.work_size / max(h, w))
        if self.factor < 1.0:
            g = cv2.resize(g, (max(1, round(w * self.factor)), max(1, round(h * self.factor))),
                           interpolation=cv2.INTER_AREA)
        return g

    def reset(self, image: np.ndarray) -> None:
        self.prev = self._grey(image)

    def _mask(self, shape, box) -> np.ndarray:
        mask = np.full(shape, 255, np.uint8)
        if box is not None:
            cx, cy, w, h = (v * self.factor for v in box)
            hw, hh = w * self.exclude / 2, h * self.exclude / 2
            x0, y0 = max(0, int(cx - hw)), max(0, int(cy - hh))
            x1, y1 = min(shape[1], int(math.ceil(cx + hw))), min(shape[0], int(math.ceil(cy + hh)))
            mask[y0:y1, x0:x1] = 0
        return mask

    def update(self, image: np.ndarray, box=None) -> np.ndarray | None:
        """The 2x3 similarity taking the previous frame's pixels to ``image``'s, or None.

        ``box``: (cx, cy, w, h) of the target in the previous frame, whose neighbourhood
        is left out (it moves on its own). ``image`` becomes the previous frame.
        """
        cur = self._grey(image)
        prev, self.prev = self.prev, cur
        if prev is None or prev.shape != cur.shape:
            return None
        pts = cv2.goodFeaturesToTrack(prev, self.max_corners, 0.01, 7, mask=self._mask(prev.shape, box),
                                      blockSize=5)
        if pts is None or len(pts) < self.min_inliers:
            return None
        nxt, status, _ = cv2.calcOpticalFlowPyrLK(prev, cur, pts, None, winSize=(15, 15), maxLevel=3,
                                                  criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.03))
        ok = status.reshape(-1) == 1
        if ok.sum() < self.min_inliers:
            return None
        p0, p1 = pts.reshape(-1, 2)[ok], nxt.reshape(-1, 2)[ok]
        m, inl = cv2.estimateAffinePartial2D(p0, p1, method=cv2.RANSAC, ransacReprojThreshold=self.ransac_px,
                                             maxIters=500, confidence=0.99, refineIters=10)
        if m is None or inl is None:
            return None
        n_in = int(inl.sum())
        if n_in < self.min_inliers or n_in < self.min_inlier_ratio * len(p0):
            return None
        scale = math.hypot(m[0, 0], m[1, 0])
        if abs(scale - 1.0) > self.max_scale_change or abs(math.atan2(m[1, 0], m[0, 0])) > self.max_rotation:
            return None
        m = m.astype(np.float64)
        m[:, 2] /= self.factor  # the linear part is the same at every resolution
        return m


def move_box(m: np.ndarray, center: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and size of a box carried by the similarity ``m`` (size scaled uniformly)."""
    c = m[:, :2] @ center + m[:, 2]
    return c, size * math.hypot(m[0, 0], m[1, 0])
