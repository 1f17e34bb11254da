"""The colour-sample page (issue 16.1) is served and writes what calibrate-colors reads."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from soccer.kernel.messages import FrameHeader
from soccer.web import calibrate


def test_calibrate_page_is_served() -> None:
    from fastapi import FastAPI
    from fastapi.testclient import TestClient

    app = FastAPI()
    app.include_router(calibrate.router)
    r = TestClient(app).get("/calibrate")
    assert r.status_code == 200 and "calibrate.js" in r.text
    js = (Path(calibrate.STATIC) / "calibrate.js").read_text()
    # the CSV header and classes are the ones `vision calibrate-colors` parses
    assert '"u,v,class\\n"' in js
    for name in ("ball", "yellow", "blue", "green", "pink", "field", "line", "other"):
        assert f'"{name}"' in js
    assert "innerHTML" not in js


def test_unidentified_robots_reach_the_dashboard_state() -> None:
    from soccer.kernel.messages import UnidentifiedRobots, UnknownRobot
    from soccer.web.state import WebState

    st = WebState()
    msg = UnidentifiedRobots(camera=1, frame=3, t_capture=1.0, t_sent=1.01, robots=[
        UnknownRobot(team="yellow", x=0.5, y=0.25), UnknownRobot(team="blue", x=1, y=2, theta=1)])
    st.on_unidentified(msg, mono=10.0)
    assert st.unidentified_json(10.2) == [
        {"team": "yellow", "x": 0.5, "y": 0.25, "theta": None},
        {"team": "blue", "x": 1.0, "y": 2.0, "theta": 1.0}]
    assert st.unidentified_json(11.0) == []  # stale after 0.5 s


def _png(h: int = 48, w: int = 64) -> tuple[np.ndarray, bytes]:
    img = np.random.default_rng(4).integers(0, 256, (h, w, 3), dtype=np.uint8)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return img, buf.tobytes()


def test_live_frame_reply_is_checked() -> None:
    from soccer.web.frames import FrameError, live_frame

    _img, png = _png()
    hdr = FrameHeader(camera=0, frame=7, t_capture=1.5, width=64, height=48).model_dump_json()
    assert live_frame(png, hdr.encode(), 1 << 20).header.frame == 7
    for payload, att, limit, why in [
        (png, hdr.encode(), 100, "limit"), (b"GIF89a...", hdr.encode(), 1 << 20, "not a PNG"),
        (png, None, 1 << 20, "no frame header"), (png, b"{}", 1 << 20, "bad frame header"),
    ]:
        with pytest.raises(FrameError, match=why):
            live_frame(payload, att, limit)


def test_live_frame_endpoint_asks_vision_over_zenoh(web_auth) -> None:
    """GET /api/vision/{camera}/frame: the token, the PNG of the camera's queryable,
    a clear 404 when no vision answers or its reply is no frame, 422 for a bad id."""
    import zenoh

    from soccer.fabric.bus import keys
    from tests.web.conftest import AUTH

    img, png = _png()
    hdr = FrameHeader(camera=3, frame=41, t_capture=12.25, width=64, height=48)

    def on_query(q: zenoh.Query) -> None:
        q.reply(keys.snapshot(3), png, encoding=zenoh.Encoding.IMAGE_PNG,
                attachment=hdr.model_dump_json().encode())

    def on_bad(q: zenoh.Query) -> None:
        q.reply(keys.snapshot(5), b"not an image", attachment=hdr.model_dump_json().encode())

    decls = [web_auth.peer.declare_queryable(keys.snapshot(3), on_query),
             web_auth.peer.declare_queryable(keys.snapshot(5), on_bad)]
    try:
        c = web_auth.client
        assert c.get("/api/vision/3/frame").status_code == 401
        r = c.get("/api/vision/3/frame", headers=AUTH)
        assert r.status_code == 200, r.text
        assert r.headers["content-type"] == "image/png" and r.headers["x-frame"] == "41"
        assert r.headers["cache-control"] == "no-store"
        got = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR)
        assert np.array_equal(got, img)  # lossless: the pixels calibrate-colors will read
        r = c.get("/api/vision/4/frame", headers=AUTH)
        assert r.status_code == 404 and "no vision service answered" in r.json()["detail"]
        r = c.get("/api/vision/5/frame", headers=AUTH)
        assert r.status_code == 404 and "not a PNG" in r.json()["detail"]
        for bad in ("64", "-1", "x"):
            assert c.get(f"/api/vision/{bad}/frame", headers=AUTH).status_code == 422
    finally:
        for d in decls:
            d.undeclare()
