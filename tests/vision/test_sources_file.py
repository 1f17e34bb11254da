"""The video-file source: paced to its fps and looped like a camera when asked."""

import time

import cv2
import numpy as np

from soccer.vision.sources import CaptureSource


def _video(path, n=5):
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    for i in range(n):
        out.write(np.full((48, 64, 3), 40 * i, np.uint8))
    out.release()
    return path


def test_file_ends_without_loop(tmp_path):
    src = CaptureSource(str(_video(tmp_path / "v.avi")))
    frames = [src.read(0.1) for _ in range(7)]
    assert sum(f is not None for f in frames) == 5 and src.ended


def test_file_loops_and_is_paced(tmp_path):
    src = CaptureSource(str(_video(tmp_path / "v.avi")), fps=50.0, loop=True)
    t0 = time.monotonic()
    got = [f for f in (src.read(1.0) for _ in range(12)) if f is not None]
    elapsed = time.monotonic() - t0
    assert len(got) == 12 and not src.ended
    assert [f.frame for f in got] == list(range(12))  # frame numbers keep counting
    assert elapsed >= 11 / 50 * 0.9  # paced: 12 frames at 50 fps take >= ~0.2 s
