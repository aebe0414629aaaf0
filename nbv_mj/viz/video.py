"""Write frames as an H.264 MP4 through imageio's ffmpeg plugin, or as a GIF where none is found."""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from pathlib import Path

import numpy as np


def mp4_encoder_available() -> bool:
    """Whether imageio can find an ffmpeg binary (imageio-ffmpeg ships one)."""
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return False
    return True


def write_video(frames: Iterable[np.ndarray], stem: Path, fps: float) -> Path:
    """Write (H, W, 3) uint8 ``frames`` to ``stem.mp4``, else ``stem.gif``; return the path.

    The frames' sides are made even (H.264 needs it) by cropping a pixel where odd.
    """
    import imageio.v2 as imageio

    if mp4_encoder_available():
        path = stem.with_suffix(".mp4")
        # quality 7 of 10 keeps a 1-minute demo at a few MB; macro_block_size 1: we crop to even ourselves
        writer = imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=1,
                                    pixelformat="yuv420p", ffmpeg_log_level="error")
    else:
        path = stem.with_suffix(".gif")
        warnings.warn(f"no MP4 encoder found (pip install imageio-ffmpeg); writing {path.name} instead",
                      stacklevel=2)
        writer = imageio.get_writer(path, mode="I", duration=1000.0 / fps, loop=0)
    with writer:
        for frame in frames:
            h, w = frame.shape[0] // 2 * 2, frame.shape[1] // 2 * 2
            writer.append_data(np.ascontiguousarray(frame[:h, :w]))
    return path
