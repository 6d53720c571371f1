"""The one sequence type every reader produces and every runner consumes."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import TdaError


@dataclass
class Sequence:
    """A single-object tracking sequence.

    ``gt`` is (N, 4) float64 ``x, y, w, h`` in 0-based pixels, one row per frame;
    invalid rows (NaN, zeros) are kept as read, metrics decide what they mean.
    ``frames`` holds the N image paths in temporal order.
    """

    name: str
    frames: list[Path]
    gt: np.ndarray
    attributes: dict[str, int] = field(default_factory=dict)
    dataset: str = ""
    # LaSOT / GOT-10k style absence flags (True: target absent), one per frame
    absent: np.ndarray | None = None
    # set when a reader did not list the frames (evaluation needs the GT only)
    num_frames: int | None = None

    def __post_init__(self):
        self.gt = np.asarray(self.gt, dtype=np.float64).reshape(-1, 4)
        self.frames = [Path(p) for p in self.frames]

    def __len__(self) -> int:
        return len(self.frames) if self.frames or self.num_frames is None else self.num_frames

    @property
    def init_box(self) -> tuple[float, float, float, float]:
        return tuple(float(v) for v in self.gt[0])  # type: ignore[return-value]

    def load_frame(self, index: int) -> np.ndarray:
        """Frame ``index`` as a BGR uint8 array; a clear error if unreadable."""
        import cv2

        path = self.frames[index]
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise TdaError(f"cannot read frame {index + 1} of sequence {self.name!r}: {path}")
        return image
