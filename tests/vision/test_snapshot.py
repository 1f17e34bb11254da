"""vision's `soccer/vision/{camera}/snapshot` queryable (the /calibrate page's live frame),
over a real Zenoh router, and web's check of what comes back (property test)."""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.fabric.bus import keys
from soccer.kernel.messages import FrameHeader
from soccer.vision.service import Snapshots
from soccer.web.frames import PNG_MAGIC, FrameError, live_frame


def _get(session, camera: int) -> list:  # noqa: ANN001
    return list(session.get(keys.snapshot(camera), timeout=5.0))


def test_snapshot_queryable_serves_the_latest_frame_losslessly(session) -> None:  # noqa: ANN001
    snaps = Snapshots(2)
    q = session.declare_queryable(keys.snapshot(2), snaps.on_query)
    try:
        (reply,) = _get(session, 2)  # before the first frame: an error reply naming it
        assert reply.ok is None and b"no frame yet" in reply.err.payload.to_bytes()
        rng = np.random.default_rng(1)
        first = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
        snaps.offer(first, 7, 100.25)
        second = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
        png_a = snaps.png()
        assert png_a is not None and snaps.png() is not None
        assert snaps.png()[0] is png_a[0]  # encoded once per frame, however many ask
        snaps.offer(second, 8, 100.5)
        (reply,) = _get(session, 2)
        got = live_frame(reply.ok.payload.to_bytes(), reply.ok.attachment.to_bytes(), 1 << 20)
        assert got.header.frame == 8 and got.header.t_capture == 100.5
        assert (got.header.width, got.header.height) == (60, 40)
        img = cv2.imdecode(np.frombuffer(got.png, np.uint8), cv2.IMREAD_UNCHANGED)
        assert np.array_equal(img, second)
    finally:
        q.undeclare()


@settings(max_examples=200, deadline=None)
@given(payload=st.binary(max_size=64), attachment=st.one_of(st.none(), st.binary(max_size=64)),
       png=st.booleans())
def test_any_reply_is_a_frame_or_a_frame_error(payload: bytes, attachment: bytes | None,
                                                png: bool) -> None:
    data = PNG_MAGIC + payload if png else payload
    try:
        f = live_frame(data, attachment, 64)
    except FrameError as exc:
        assert str(exc)
    else:
        assert f.png.startswith(PNG_MAGIC) and len(f.png) <= 64
        assert isinstance(f.header, FrameHeader)
