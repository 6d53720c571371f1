"""Tiny synthetic videos for the mining tests: textured background, moving textured boxes."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def make_video(folder: Path, n_frames: int = 24, size=(160, 120), objects=2, seed=0, shift=(0.0, 0.0)):
    """Frames ``folder/000001.jpg…`` and the GT x, y, w, h per object (n_frames, objects, 4)."""
    rng = np.random.default_rng(seed)
    W, H = size
    folder.mkdir(parents=True, exist_ok=True)
    bg = cv2.GaussianBlur(rng.integers(0, 255, (H * 2, W * 2, 3)).astype(np.uint8), (0, 0), 2)
    tex = [cv2.GaussianBlur(rng.integers(0, 255, (40, 40, 3)).astype(np.uint8), (0, 0), 1) for _ in range(objects)]
    starts = [np.array([20.0 + 60 * k, 30.0 + 30 * k]) for k in range(objects)]
    vel = [np.array([2.0, 0.5]) if k % 2 == 0 else np.array([-1.5, 1.0]) for k in range(objects)]
    gt = np.zeros((n_frames, objects, 4))
    for t in range(n_frames):
        off = (np.array(shift) * t).astype(int)
        frame = bg[H // 2 + off[1]: H // 2 + off[1] + H, W // 2 + off[0]: W // 2 + off[0] + W].copy()
        for k in range(objects):
            x, y = starts[k] + vel[k] * t
            w, h = 20, 16
            xi, yi = int(round(x)), int(round(y))
            frame[yi:yi + h, xi:xi + w] = tex[k][:h, :w]
            gt[t, k] = (xi, yi, w, h)
        cv2.imwrite(str(folder / f"{t + 1:06d}.jpg"), frame, [cv2.IMWRITE_JPEG_QUALITY, 95])
    return gt


def write_detections(root: Path, video: str, gt: np.ndarray, miss_every: int = 0, score: float = 0.9,
                     names=None):
    """Official per-frame files from the GT (optionally every ``miss_every``-th frame empty)."""
    d = root / video
    d.mkdir(parents=True, exist_ok=True)
    for t in range(len(gt)):
        lines = []
        if not (miss_every and t % miss_every == miss_every - 1):
            for b in gt[t]:
                lines.append(f"{b[0]:.2f},{b[1]:.2f},{b[0] + b[2]:.2f},{b[1] + b[3]:.2f},{score},1\n")
        name = names[t] if names else f"{t + 1:06d}"
        (d / f"{name}.txt").write_text("".join(lines))


def three_videos(root: Path) -> dict[str, np.ndarray]:
    """Three frame-folder videos under root/videos (a and c with two objects, b with one) and
    detections from their ground truth under root/dets (video a missing every fifth frame)."""
    gts = {}
    for i, name in enumerate(("a", "b", "c")):
        gts[name] = make_video(root / "videos" / name, n_frames=20, objects=2 if name != "b" else 1, seed=i)
        write_detections(root / "dets", name, gts[name], miss_every=5 if name == "a" else 0)
    return gts
