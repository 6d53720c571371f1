"""Frame sources: a video file, a folder of images, or a camera."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import TdaError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")


def list_images(folder: str | Path) -> list[Path]:
    folder = Path(folder)
    if not folder.is_dir():
        raise TdaError(f"frames folder not found: {folder}")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
    if not files:
        raise TdaError(f"no images (.jpg, .png, ...) in frames folder {folder}")
    return files


def read_image(path: str | Path) -> np.ndarray:
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise TdaError(f"cannot read image {path}")
    return image


class FrameSource:
    """Iterates BGR frames; ``len()`` is the frame count where it is known (else 0)."""

    def __init__(self, video: str | Path | None = None, frames: str | Path | None = None,
                 camera: int | None = None):
        given = [v is not None for v in (video, frames, camera)]
        if sum(given) != 1:
            raise TdaError("give exactly one of --video FILE, --frames DIR, --camera INDEX")
        self.video, self.camera = video, camera
        self.files: list[Path] = list_images(frames) if frames is not None else []
        self.name = Path(frames).name if frames is not None else (Path(video).stem if video else f"camera{camera}")
        self._cap = None
        self._count = len(self.files)
        self.fps = 30.0
        if video is not None or camera is not None:
            import cv2

            if video is not None:
                if not Path(video).is_file():
                    raise TdaError(f"video not found: {video}")
                cap = cv2.VideoCapture(str(video))
                what = f"video {video}"
            else:
                cap = cv2.VideoCapture(int(camera))
                what = f"camera {camera}"
            if not cap.isOpened():
                raise TdaError(f"cannot open {what}")
            self._cap = cap
            self._count = max(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), 0) if video is not None else 0
            fps = cap.get(cv2.CAP_PROP_FPS)
            if fps and fps > 0:
                self.fps = float(fps)
            self._what = what

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[np.ndarray]:
        if self.files:
            for path in self.files:
                yield read_image(path)
            return
        cap = self._cap
        first = True
        while True:
            ok, frame = cap.read()
            if not ok or frame is None:
                if first:
                    raise TdaError(f"cannot read any frame from {self._what}")
                break
            first = False
            yield frame

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None
