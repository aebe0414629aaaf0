"""Videos: an MP4 through imageio-ffmpeg, a GIF (said once) where no encoder is found."""

from __future__ import annotations

import warnings

import imageio.v2 as imageio
import numpy as np
import pytest

from nbv_mj.viz import video


def _frames(n: int) -> list[np.ndarray]:
    return [np.full((61, 81, 3), 10 * i, dtype=np.uint8) for i in range(n)]  # odd sides: cropped even


def test_mp4(tmp_path):
    if not video.mp4_encoder_available():
        pytest.skip("no ffmpeg for imageio here")
    path = video.write_video(_frames(12), tmp_path / "clip", fps=10)
    assert path.suffix == ".mp4"
    reader = imageio.get_reader(path)
    assert reader.count_frames() == 12
    assert reader.get_meta_data()["fps"] == 10 and reader.get_data(0).shape == (60, 80, 3)


def test_gif_fallback_warns_once(tmp_path, monkeypatch):
    monkeypatch.setattr(video, "mp4_encoder_available", lambda: False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        path = video.write_video(_frames(5), tmp_path / "clip", fps=10)
    assert path.suffix == ".gif" and len(caught) == 1 and "imageio-ffmpeg" in str(caught[0].message)
    frames = imageio.mimread(path)
    assert len(frames) == 5 and frames[0].shape[:2] == (60, 80)
