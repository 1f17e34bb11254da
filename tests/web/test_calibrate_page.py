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
