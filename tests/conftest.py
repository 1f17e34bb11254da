"""Shared fixtures: a real Zenoh router on a free loopback port, sessions, processes."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from soccer.fabric.bus import free_port  # noqa: F401 - tests import it from here
from soccer.tools.launch import Launched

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


class Proc(Launched):
    """A `soccer-host ...` subprocess with its output captured to a file (the one
    launcher, soccer/tools/launch.py); `.p` is its Popen."""

    def __init__(self, args: list[str], log_path: Path, env: dict[str, str] | None = None):
        super().__init__(args, env=env, log_path=log_path)

    @property
    def p(self) -> subprocess.Popen[bytes]:
        return self.proc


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
