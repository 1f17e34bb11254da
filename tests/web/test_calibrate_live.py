"""/calibrate on a live frame (issue 16.1, vision2 item 2), in a real browser: simbot's
camera -> the vision service (its snapshot queryable) -> web (a real process with an API
token) -> Chromium clicks colour samples on that frame, and the CSV + downloaded frame
give `calibrate-colors` a table that classifies what was clicked."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from tests.conftest import free_port, wait_until
from tests.web.test_browser import ARGS, CHROMIUM, wait_js

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not CHROMIUM.exists(), reason="/usr/bin/chromium is absent")]
TOKEN = "calib-live-token"


def test_calibrate_page_clicks_on_a_live_frame(router_endpoint, procs, tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    s = bus.open_session([router_endpoint])
    vision = procs("vision", "--camera", "0", "--source", "zenoh", "--connect", router_endpoint)
    simbot = procs("simbot", "--robots", "2", "--connect", router_endpoint, "--radio",
                   f"udp://127.0.0.1:{free_port(socket.SOCK_DGRAM)}", "--start",
                   "0.5,0.5,0;1.5,1.0,90", "--ball", "1.0,1.8", "--camera-fps", "10",
                   "--delay-ms", "50")
    port = free_port()
    web = procs("web", "--port", str(port), "--connect", router_endpoint, "--db",
                str(tmp_path / "goals.sqlite"), env={"SOCCER_API_TOKEN": TOKEN})
    for svc, p in (("vision", vision), ("simbot", simbot), ("web", web)):
        assert bus.wait_alive(s, keys.alive(svc, "0"), timeout_s=60), p.output()[-3000:]
    url = f"http://127.0.0.1:{port}"
    auth = {"Authorization": f"Bearer {TOKEN}"}

    def frame_ready() -> bool:
        return httpx.get(f"{url}/api/vision/0/frame", headers=auth, timeout=10).status_code == 200

    assert wait_until(frame_ready, 60, poll_s=0.5), vision.output()[-3000:]
    assert httpx.get(f"{url}/api/vision/0/frame", timeout=10).status_code == 401
    r = httpx.get(f"{url}/api/vision/1/frame", headers=auth, timeout=10)
    assert r.status_code == 404 and "camera 1" in r.json()["detail"]

    # where simbot drew the ball and robot 0's centre (the ideal virtual camera)
    from soccer.vision.geometry import CameraModel

    model = CameraModel.virtual(1280, 1024)
    ball_uv = model.field_to_pixel(np.array([[1.0, 1.8]]), 0.0215)[0]
    centre_uv = model.field_to_pixel(np.array([[0.5, 0.5]]))[0]
    carpet_uv = model.field_to_pixel(np.array([[1.0, 0.2]]), 0.0)[0]
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 1000})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.goto(url + "/calibrate")
        page.click("#live")  # no token yet: the page says so
        wait_js(page, "() => document.querySelector('#status').textContent"
                ".includes('unauthorised')", timeout=15_000)
        errors.clear()  # the 401 shows up as a failed resource in the console: expected
        page.evaluate(f"localStorage.setItem('soccer_token', {TOKEN!r})")
        page.click("#live")
        wait_js(page, "() => window.calib.width === 1280 && window.calib.height === 1024",
                timeout=15_000)
        assert page.evaluate("window.calib.fileName").startswith("camera0-frame")
        assert page.is_visible("#saveframe")

        def click(uv: np.ndarray, cls: str) -> None:
            page.click(f"#classes button[data-cls='{cls}']")
            x, y = page.evaluate(
                "([u, v]) => { const r = document.querySelector('#frame')"
                ".getBoundingClientRect(); return [r.left + (u + 0.5) * r.width / 1280,"
                " r.top + (v + 0.5) * r.height / 1024]; }", [float(uv[0]), float(uv[1])])
            page.mouse.click(x, y)

        for du, dv in ((0, 0), (1, 0), (0, 1)):
            click(ball_uv + (du, dv), "ball")
            click(centre_uv + (du, dv), "blue")
            click(carpet_uv + (3 * du, 3 * dv), "field")
        wait_js(page, "() => window.calib.samples.length === 9")
        csv = page.evaluate("window.calib.samplesCsv()")
        with page.expect_download() as dl:
            page.click("#saveframe")
        frame_png = tmp_path / "frame.png"
        dl.value.save_as(frame_png)
        browser.close()
    assert errors == [], errors
    rows = [r.split(",") for r in csv.strip().splitlines()[1:]]
    assert len(rows) == 9
    for u, v, cls in rows:  # the clicked pixels are where the test clicked
        want = {"ball": ball_uv, "blue": centre_uv, "field": carpet_uv}[cls]
        assert abs(int(u) - want[0]) <= 4 and abs(int(v) - want[1]) <= 4, (u, v, cls)
    img = cv2.imread(str(frame_png))
    assert img is not None and img.shape == (1024, 1280, 3)
    # the downloaded frame has simbot's colours where the samples are: orange ball, blue centre
    b, g, r_ = (int(c) for c in img[int(round(ball_uv[1])), int(round(ball_uv[0]))])
    assert r_ > 150 and b < 80, (b, g, r_)
    b, g, r_ = (int(c) for c in img[int(round(centre_uv[1])), int(round(centre_uv[0]))])
    assert b > 150 and r_ < 80, (b, g, r_)
    # ... and calibrate-colors turns the two files into a table that classifies them
    samples = tmp_path / "SAMPLES.csv"
    samples.write_text(csv)
    out = subprocess.run(
        [sys.executable, "-m", "soccer.tools.cli", "vision", "calibrate-colors", "--image",
         str(frame_png), "--samples", str(samples), "--out", str(tmp_path / "lab.npz")],
        capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    from soccer.vision import marker
    from soccer.vision.lut import ColorLut

    cls = ColorLut.load(tmp_path / "lab.npz").classify(img)
    for uv, want in ((ball_uv, marker.ORANGE), (centre_uv, marker.BLUE),
                     (carpet_uv, marker.NONE)):
        assert cls[int(round(uv[1])), int(round(uv[0]))] == want
    s.close()
