"""Shared fixtures: a real Zenoh router on a free loopback port, sessions, processes."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from soccer.fabric.bus import free_port  # noqa: F401 - tests import it from here

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"



def child_pids(pid: int) -> list[int]:
    """Pids whose parent is `pid`, read from /proc (to check that nothing is orphaned)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


def wait_until(pred: Callable[[], bool], timeout_s: float, poll_s: float = 0.02) -> bool:
    """Poll `pred` until true or `timeout_s` passes (bounded wait, no bare sleeps)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(poll_s)
    return bool(pred())


@pytest.fixture
def router_endpoint() -> Iterator[str]:
    """An in-process Zenoh router on a free port; yields its endpoint."""
    from soccer.fabric import router

    r = router.BackgroundRouter()
    yield r.endpoint
    r.stop()


@pytest.fixture
def session(router_endpoint: str) -> Iterator[object]:
    from soccer.fabric import bus

    s = bus.open_session([router_endpoint])
    yield s
    s.close()


class Proc:
    """A `soccer-host ...` subprocess with its output captured to a file."""

    def __init__(self, args: list[str], log_path: Path, env: dict[str, str] | None = None):
        self.args = args
        self.log_path = log_path
        self._log = open(log_path, "wb")  # noqa: SIM115 - closed in stop()
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.p = subprocess.Popen(
            [sys.executable, "-m", "soccer.tools.cli", *args],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=full_env,
            cwd=REPO,
        )

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.p.poll() is None

    def stop(self, timeout_s: float = 10.0) -> int:
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        self._log.close()
        return int(self.p.returncode)


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[Callable[..., Proc]]:
    """Factory for service subprocesses; all are stopped at teardown."""
    started: list[Proc] = []

    def start(*args: str, env: dict[str, str] | None = None, name: str | None = None) -> Proc:
        p = Proc(list(args), tmp_path / f"{name or args[0]}-{len(started)}.log", env)
        started.append(p)
        return p

    yield start
    for p in reversed(started):
        p.stop()


MULTI_PROCESS_MODULES = {
    "test_up.py", "test_up_system.py", "test_compose.py", "test_browser.py", "test_e2e.py",
    "test_service.py", "test_bench.py", "test_live_bench.py", "test_cli.py", "test_live.py",
}
"""Test modules whose tests start service processes or a browser themselves."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Tests that run real service processes get one rerun (pytest-rerunfailures).

    They assert on outcomes of several real-time processes sharing two cores with whatever
    else runs; one retry keeps a scheduling hiccup from failing CI, and the rerun is
    reported in the summary ("R"), so a test that needs it is visible, not hidden.
    """
    for item in items:
        fixtures = getattr(item, "fixturenames", ())
        multi_process = item.path.name in MULTI_PROCESS_MODULES
        if item.get_closest_marker("slow") or "procs" in fixtures or multi_process:
            if item.get_closest_marker("flaky") is None:
                item.add_marker(pytest.mark.flaky(reruns=1, reruns_delay=1))
