"""A real browser (Debian's chromium via Playwright) against a running system.

Three ways to get the system under test (SOCCER_E2E=up|fake|url):

- `up` (the default when every service exists): the test starts the whole system,
  `soccer-host up --robots 3` (router, simbot, radio, vision, control, web) on free ports.
- `fake`: a Zenoh router, `soccer-host web` as a real process and `FakeWorld`
  (tests/web/fakeworld.py: robots that drive to their goals and stop on e-stop,
  publishing real Telemetry over Zenoh), for testing the web service on its own.
- `url`: a system that is already running, e.g.

      SOCCER_E2E_URL=http://127.0.0.1:8000 SOCCER_E2E_CONNECT=tcp/127.0.0.1:7447 \\
          [SOCCER_E2E_ROBOTS=0,1,2] [SOCCER_API_TOKEN=...] pytest tests/web/test_browser.py

It saves a screenshot (to docs/dashboard.png with SOCCER_UPDATE_SCREENSHOT=1).
"""

from __future__ import annotations

import math
import os
import socket
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Estop, Goal
from tests.conftest import REPO, free_port, wait_until

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
# the README picture is refreshed only on request (SOCCER_UPDATE_SCREENSHOT=1); otherwise the
# screenshot goes to the temp dir so a test run leaves the work tree clean
SCREENSHOT = (REPO / "docs" / "dashboard.png" if os.environ.get("SOCCER_UPDATE_SCREENSHOT")
              else Path(tempfile.gettempdir()) / "soccer-dashboard.png")

pytestmark = pytest.mark.skipif(not CHROMIUM.exists(),
                                reason="/usr/bin/chromium is absent (apt-get install chromium)")


def _mode() -> str:
    """'url' (a system already running), 'up' (start the full system) or 'fake'."""
    if os.environ.get("SOCCER_E2E"):
        return os.environ["SOCCER_E2E"]
    if os.environ.get("SOCCER_E2E_URL"):
        return "url"
    import importlib.util

    mods = ("soccer.tools.up", "soccer.simbot.service", "soccer.radio.service",
            "soccer.vision.service", "soccer.control.service")
    full = all(importlib.util.find_spec(m) for m in mods)
    return "up" if full else "fake"


@dataclass
class System:
    url: str
    session: object  # zenoh session on the system's router, to watch goals and e-stop
    robots: tuple[int, ...]
    headers: dict[str, str]
    external: bool


@pytest.fixture
def system(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[System]:
    token = os.environ.get("SOCCER_API_TOKEN", "")
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    if _mode() == "up":  # the whole system with simbot, started here
        endpoint, port = f"tcp/127.0.0.1:{free_port()}", free_port()
        up = request.getfixturevalue("procs")(
            "up", "--robots", "3", "--port", str(port), "--listen", endpoint,
            "--radio-port", str(free_port(socket.SOCK_DGRAM)), "--data-dir", str(tmp_path),
            name="up")
        s = bus.open_session([endpoint])
        url = f"http://127.0.0.1:{port}"

        def robots_seen() -> bool:
            try:
                rs = httpx.get(f"{url}/api/robots", timeout=5).json()["robots"]
            except httpx.HTTPError:
                return False
            return sum(1 for r in rs if r["pose"] is not None) >= 3

        assert wait_until(robots_seen, 120, poll_s=0.5), up.output()[-3000:]
        # poses alone only mean vision is up: wait for every service (control last)
        for svc in ("simbot", "radio", "vision", "control", "web"):
            assert bus.wait_alive(s, f"soccer/alive/{svc}/*", timeout_s=60), up.output()[-3000:]
        yield System(url, s, (0, 1, 2), headers, True)
        s.close()
        return
    if _mode() == "url":
        ids = tuple(bus.parse_ids(os.environ.get("SOCCER_E2E_ROBOTS", "0,1,2")))
        s = bus.open_session([os.environ.get("SOCCER_E2E_CONNECT", bus.DEFAULT_ENDPOINT)])
        yield System(os.environ["SOCCER_E2E_URL"].rstrip("/"), s, ids, headers, True)
        s.close()
        return
    from tests.web.fakeworld import FakeWorld

    endpoint = request.getfixturevalue("router_endpoint")
    procs = request.getfixturevalue("procs")
    port = free_port()
    s = bus.open_session([endpoint])
    web = procs("web", "--port", str(port), "--connect", endpoint, "--db",
                str(tmp_path / "goals.sqlite"), "--robots", "4")
    assert bus.wait_alive(s, keys.alive("web", "0"), timeout_s=60), web.output()
    world = FakeWorld([endpoint], ids=(0, 1, 2)).start()
    yield System(f"http://127.0.0.1:{port}", s, (0, 1, 2), headers, False)
    world.close()
    s.close()


def wait_js(page, expr: str, arg: object = None, timeout: float = 10_000) -> None:
    """page.wait_for_function without its in-page eval, which the dashboard's CSP
    (script-src 'self', no 'unsafe-eval') refuses: poll page.evaluate (run over CDP)."""
    ok = wait_until(lambda: bool(page.evaluate(expr, arg)), timeout / 1000, poll_s=0.05)
    assert ok, expr


def _robot(system: System, rid: int) -> dict:
    return httpx.get(f"{system.url}/api/robots/{rid}", timeout=10).json()


def test_dashboard_end_to_end(system: System) -> None:
    from playwright.sync_api import sync_playwright

    goals: list[Goal] = []
    estops: list[Estop] = []
    lock = threading.Lock()

    def on_goal(_k: str, g: Goal) -> None:
        with lock:
            goals.append(g)

    subs = [bus.subscribe(system.session, keys.ALL_GOALS, Goal, on_goal),
            bus.subscribe(system.session, keys.ESTOP, Estop, lambda _k, e: estops.append(e))]
    a, b, c = system.robots[:3]
    api = httpx.Client(base_url=system.url, headers=system.headers, timeout=10)
    api.delete("/api/estop")
    # get a robot moving before the page opens, so there is a path to draw
    assert api.put(f"/api/robots/{c}/goal", json={"x": -0.5, "y": 1.8, "theta": 3.0}).is_success

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 900})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        if system.headers:
            page.add_init_script(
                f"localStorage.setItem('soccer_token', {system.headers['Authorization'][7:]!r})")
        page.goto(system.url + "/")

        # the page loads and draws the robots
        wait_js(page, f"() => window.dash && window.dash.drawnRobots >= {len(system.robots)}",
                timeout=30_000)
        # ... and they move: robot b is sent to whichever of two far points is farther from it,
        # only now, so that it cannot have arrived before the page drew it (a slow CI host
        # once took that long to open the page)
        start = page.evaluate(f"window.dash.robots.get({b}).measured")
        far = max([(2.4, 2.0), (0.0, -0.2)], key=lambda q: math.dist(q, start[:2]))
        assert api.put(f"/api/robots/{b}/goal",
                       json={"x": far[0], "y": far[1], "theta": 1.0}).is_success
        wait_js(
            page, f"(s) => {{ const m = window.dash.robots.get({b}).measured;"
            " return Math.hypot(m[0] - s[0], m[1] - s[1]) > 0.05; }", arg=start, timeout=30_000)

        # select robot a by clicking it, then click the field: a goal is set
        ax, ay = page.evaluate(
            f"window.dash.fieldToClient(...window.dash.robots.get({a}).measured)")
        page.mouse.click(ax, ay)
        wait_js(page, f"() => window.dash.selected === {a}", timeout=10_000)
        # (a point well away from the other robots' paths: a click near a robot selects it)
        gx, gy = page.evaluate("window.dash.fieldToClient(2.0, 0.5)")
        page.mouse.click(gx, gy)

        def goal_a() -> dict | None:
            return _robot(system, a)["goal"]

        assert wait_until(lambda: goal_a() is not None and abs(goal_a()["x"] - 2.0) < 0.02, 15)
        assert abs(goal_a()["y"] - 0.5) < 0.02
        assert wait_until(lambda: any(g.robot_id == a and abs(g.x - 2.0) < 0.02 for g in goals),
                          15)  # seen on Zenoh

        # drag sets the heading: press at (1.0, 2.0), drag towards +y, release -> theta ~ pi/2
        px, py = page.evaluate("window.dash.fieldToClient(1.0, 2.0)")
        qx, qy = page.evaluate("window.dash.fieldToClient(1.0, 2.4)")
        page.mouse.move(px, py)
        page.mouse.down()
        page.mouse.move(qx, qy, steps=8)
        page.mouse.up()
        assert wait_until(lambda: abs(goal_a()["y"] - 2.0) < 0.02, 15)
        assert abs(goal_a()["theta"] - math.pi / 2) < 0.1, goal_a()
        assert wait_until(lambda: any(g.robot_id == a and abs(g.y - 2.0) < 0.02
                                      and abs(g.theta - math.pi / 2) < 0.1 for g in goals), 15)

        # robot a now moves towards its goal; take the README screenshot while things move
        a0 = _robot(system, a)["pose"]
        assert wait_until(lambda: math.dist((a0["x"], a0["y"]), (
            _robot(system, a)["pose"]["x"], _robot(system, a)["pose"]["y"])) > 0.05, 30)
        page.wait_for_timeout(1500)  # let the trails grow a little for the picture
        SCREENSHOT.parent.mkdir(exist_ok=True)
        page.screenshot(path=str(SCREENSHOT))
        assert SCREENSHOT.stat().st_size > 10_000  # a real picture, not an empty page

        # the e-stop button stops them
        page.click("#estop")
        assert wait_until(lambda: any(e.active for e in estops), 10)
        assert wait_until(lambda: api.get("/api/estop").json()["active"], 10)
        wait_js(page, "() => window.dash.estop === true", timeout=10_000)

        def poses() -> list[tuple[float, float]]:
            return [(r["pose"]["x"], r["pose"]["y"]) for r in (_robot(system, i)
                                                                for i in system.robots)]

        assert wait_until(lambda: all(_robot(system, i)["state"] == "estop"
                                      for i in system.robots), 15)

        def still() -> bool:  # stopped: no robot moves more than 1 cm over 0.5 s
            before = poses()
            time.sleep(0.5)
            return all(math.dist(p, q) < 0.01 for p, q in zip(before, poses(), strict=True))

        assert wait_until(still, 15, poll_s=0.0)
        assert errors == [], errors
        browser.close()
    api.delete("/api/estop")
    if not system.external:
        for rid in system.robots:
            api.delete(f"/api/robots/{rid}/goal")
    bus.close_quietly(subs)
    api.close()


XSS_KEY = "soccer/alive/<img src=x onerror=window.__xss=1>/0"


def test_dashboard_is_xss_safe_csp_clean_and_docs_work_offline(router_endpoint, procs,
                                                                tmp_path) -> None:
    """Issue 14 items 6, 9 and issue 13 item 2 in a real browser: a hostile liveliness key
    is shown as text, the CSP blocks nothing the page needs, a restored goal can be armed
    from the dashboard, and /docs renders with every non-local request refused."""
    from playwright.sync_api import sync_playwright

    from soccer.web.goals import GoalStore

    db = tmp_path / "goals.sqlite"
    store = GoalStore(db)
    store.set(Goal(robot_id=1, x=1.0, y=1.0, theta=0.0))
    store.close()
    s = bus.open_session([router_endpoint])
    token = s.liveliness().declare_token(XSS_KEY)
    port = free_port()
    web = procs("web", "--port", str(port), "--connect", router_endpoint, "--db", str(db),
                "--robots", "4")  # fmt: skip
    assert bus.wait_alive(s, keys.alive("web", "0"), timeout_s=60), web.output()
    url = f"http://127.0.0.1:{port}"
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        problems: list[str] = []
        outside: list[str] = []
        page.on("pageerror", lambda e: problems.append(str(e)))
        page.on("console", lambda m: problems.append(m.text)
                if m.type == "error" or "Content Security Policy" in m.text else None)

        def local_only(route) -> None:  # offline: anything not from us is refused
            if route.request.url.startswith(url):
                route.continue_()
            else:
                outside.append(route.request.url)
                route.abort()

        page.route("**/*", local_only)
        page.goto(url + "/")
        wait_js(page, "() => document.querySelector('#services').textContent"
                ".includes('<img src=x')", timeout=20_000)  # fmt: skip
        assert page.evaluate("document.querySelectorAll('#services img').length") == 0
        assert page.evaluate("window.__xss") is None
        # the restored goal waits to be armed; the header button arms it
        page.wait_for_selector("#armall:not([hidden])", timeout=20_000)
        assert httpx.get(f"{url}/api/robots/1/goal", timeout=10).json()["armed"] is False
        page.click("#armall")
        assert wait_until(lambda: httpx.get(f"{url}/api/robots/1/goal", timeout=10)
                          .json()["armed"] is True, 10)  # fmt: skip
        page.wait_for_selector("#armall[hidden]", state="attached", timeout=10_000)
        # /docs: Swagger UI from local files renders the operations
        page.goto(url + "/docs")
        page.wait_for_selector(".opblock", timeout=30_000)
        assert page.locator(".opblock").count() >= 10
        browser.close()
    token.undeclare()
    s.close()
    assert outside == [], outside
    assert problems == [], problems
