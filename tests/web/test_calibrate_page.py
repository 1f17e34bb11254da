"""The colour-sample page (issue 16.1) is served and writes what calibrate-colors reads."""

from __future__ import annotations

from pathlib import Path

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
