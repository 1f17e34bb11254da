"""Frame sources: the zenoh frame codec, video files, image folders, bad specs."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.vision.sources import (
    CaptureSource,
    DirSource,
    SourceError,
    decode_frame,
    frame_sample,
    open_source,
)


@settings(max_examples=30, deadline=None)
@given(w=st.integers(1, 64), h=st.integers(1, 48), gray=st.booleans(), seed=st.integers(0, 99),
       frame=st.integers(0, 2**31), t=st.floats(0, 2e9))
def test_frame_codec_round_trip(w: int, h: int, gray: bool, seed: int, frame: int,
                                t: float) -> None:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (h, w) if gray else (h, w, 3), dtype=np.uint8)
    payload, att = frame_sample(img, 4, frame, t)
    f = decode_frame(att, payload)
    assert f.frame == frame and f.t_capture == t and f.image.shape == (h, w, 3)
    expect = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if gray else img
    assert np.array_equal(f.image, expect)


def test_malformed_frames_say_what_is_wrong() -> None:
    img = np.zeros((4, 5, 3), np.uint8)
    payload, att = frame_sample(img, 0, 1, 10.0)
    with pytest.raises(ValueError, match="without a FrameHeader"):
        decode_frame(None, payload)
    with pytest.raises(ValueError, match="invalid FrameHeader"):
        decode_frame(b"{broken", payload)
    with pytest.raises(ValueError, match="payload is 59 bytes"):
        decode_frame(att, payload[:-1])
    hdr = json.loads(att)
    hdr["width"] = -5
    with pytest.raises(ValueError, match="width"):
        decode_frame(json.dumps(hdr).encode(), payload)


def test_video_file_source_stamps_frames_at_grab_and_ends(tmp_path) -> None:
    path = tmp_path / "clip.avi"
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (64, 48))
    assert wr.isOpened()
    for i in range(5):
        wr.write(np.full((48, 64, 3), 40 * i, np.uint8))
    wr.release()
    clock = iter(float(t) for t in range(100, 200))
    src = CaptureSource(str(path), clock=lambda: next(clock))
    frames = []
    while not src.ended:
        f = src.read(0.1)
        if f is not None:
            frames.append(f)
    src.close()
    assert [f.frame for f in frames] == [0, 1, 2, 3, 4]
    assert [f.t_capture for f in frames] == [100.0, 101.0, 102.0, 103.0, 104.0]
    assert frames[0].image.shape == (48, 64, 3)


def test_dir_source_order_and_bad_specs(tmp_path) -> None:
    for name in ("b.png", "a.png", "notes.txt"):
        if name.endswith(".png"):
            cv2.imwrite(str(tmp_path / name), np.full((8, 8, 3), ord(name[0]), np.uint8))
        else:
            (tmp_path / name).write_text("ignored")
    src = DirSource(tmp_path)
    got = [src.read(0.1) for _ in range(3)]
    assert [int(f.image[0, 0, 0]) for f in got[:2] if f] == [ord("a"), ord("b")]
    assert got[2] is None and src.ended
    for spec, msg in [("dir:/no/such", "not a folder"), ("file:/no/such.mp4", "no such file"),
                      ("device:x", "integer"), ("camera:1", "unknown source"),
                      ("zenoh", "needs a session")]:
        with pytest.raises(SourceError, match=msg):
            open_source(spec, None, 0)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SourceError, match="no images"):
        DirSource(empty)
