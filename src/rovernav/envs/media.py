"""PNG and GIF writing shared by every world's viewer (parent folders are created)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def write_png(frame: np.ndarray, path: str | Path) -> Path:
    """Write one RGB frame as PNG."""
    import imageio.v3 as iio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, frame)
    return path


#: Frame rates a GIF can hold: it stores each frame's duration in hundredths of a second,
#: from 1 (100 fps) to 65,535 (a frame of 655 s; we stop at 100 s a frame).
FPS_RANGE = (0.01, 100.0)


def frame_ms(fps: float) -> int:
    """Milliseconds each GIF frame shows at ``fps`` (rounded to 10 ms); ``ValueError``
    unless ``fps`` is a number in ``FPS_RANGE``."""
    lo, hi = FPS_RANGE
    if not (isinstance(fps, int | float) and math.isfinite(fps) and lo <= fps <= hi):
        raise ValueError(f"fps must be a number in [{lo:g}, {hi:g}], got {fps!r}")
    return max(10, 10 * round(100.0 / fps))


def write_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 4.0) -> Path:
    """Write ``frames`` (same shape) as a looping GIF at ``fps`` frames per second.

    Pillow, which writes the GIF, takes each frame's duration in milliseconds (an earlier
    version passed ``1 / fps`` seconds here, which it stored as 0: viewers played the
    frames as fast as they could)."""
    import imageio.v3 as iio

    ms = frame_ms(fps)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, np.stack(list(frames)), duration=ms, loop=0)
    return path


def write_frames(frames: Sequence[np.ndarray], folder: str | Path) -> list[Path]:
    """Write ``frames`` as ``frame-0000.png``, ``frame-0001.png``, ... in ``folder``."""
    folder = Path(folder)
    return [write_png(f, folder / f"frame-{i:04d}.png") for i, f in enumerate(frames)]
