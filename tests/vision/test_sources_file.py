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


class _Recorder:
    """Wraps a VideoCapture and logs the order of grab/retrieve and clock reads."""

    def __init__(self, cap, log):
        self.cap, self.log = cap, log

    def grab(self):
        self.log.append("grab")
        return self.cap.grab()

    def retrieve(self):
        self.log.append("retrieve")
        return self.cap.retrieve()

    def set(self, *a):
        return self.cap.set(*a)

    def release(self):
        self.cap.release()


def test_file_stamps_after_decoding(tmp_path):
    log: list[str] = []

    def clock():
        log.append("stamp")
        return time.time()

    src = CaptureSource(str(_video(tmp_path / "v.avi")), clock=clock)
    src._cap = _Recorder(src._cap, log)
    assert src.read(1.0) is not None
    # the stamp the frame carries is the last clock read, after the frame was decoded
    assert log[-1] == "stamp" and "retrieve" in log and log.index("retrieve") < len(log) - 1


def test_dir_stamps_after_decoding(tmp_path, monkeypatch):
    from soccer.vision import sources

    cv2.imwrite(str(tmp_path / "a.png"), np.full((48, 64, 3), 90, np.uint8))
    log: list[str] = []
    real = sources.cv2.imread

    def imread(*a, **k):
        log.append("decode")
        return real(*a, **k)

    monkeypatch.setattr(sources.cv2, "imread", imread)

    def clock():
        log.append("stamp")
        return 123.0

    src = sources.DirSource(tmp_path, clock=clock)
    f = src.read(1.0)
    assert f is not None and f.t_capture == 123.0
    assert log == ["decode", "stamp"]
