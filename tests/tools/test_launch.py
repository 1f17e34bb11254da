"""The one process launcher (soccer/tools/launch.py): real processes, a real router."""

from __future__ import annotations

import os
import sys
import textwrap
import time
from pathlib import Path

from soccer.fabric import bus
from soccer.tools.launch import Launched, cli_argv
from tests.conftest import wait_until

TOKEN = textwrap.dedent(
    """
    import os, signal, sys, time
    from soccer.fabric import bus
    if sys.argv[3] == "stubborn":
        signal.signal(signal.SIGTERM, lambda *a: print("ignoring SIGTERM", flush=True))
    s = bus.open_session([sys.argv[1]])
    tok = s.liveliness().declare_token(sys.argv[2])
    print(f"ready {os.environ.get('LAUNCH_TEST', '-')}", flush=True)
    while True:
        time.sleep(0.2)
    """
)


def test_env_log_lines_liveliness_and_stop(router_endpoint: str, session: object,
                                           tmp_path: Path) -> None:
    key = "soccer/alive/launch-test/0"
    lines: list[str] = []
    p = Launched(["launch-test"], argv=[sys.executable, "-c", TOKEN, router_endpoint, key, "ok"],
                 env={"LAUNCH_TEST": "from-env"}, log_path=tmp_path / "child.log",
                 on_line=lines.append)
    try:
        assert p.wait_alive(session, key, timeout_s=30), p.output()
        assert wait_until(lambda: "ready from-env" in lines, 10), lines
        assert os.getpgid(p.pid) == p.pid  # a process group of its own
    finally:
        code = p.stop(timeout_s=10)
    assert code != 0 and not p.alive() and not p.killed
    assert "ready from-env" in (tmp_path / "child.log").read_text()
    assert wait_until(lambda: not bus.alive_tokens(session, key, timeout_s=0.3), 10)  # type: ignore[arg-type]


def test_wait_alive_gives_up_as_soon_as_the_child_exits(session: object,
                                                        tmp_path: Path) -> None:
    args = ["control", "--robots", "0-99", "--instance", "launch-test"]
    p = Launched(args, log_path=tmp_path / "bad.log")
    t0 = time.monotonic()
    assert not p.wait_alive(session, "soccer/alive/control/launch-test", timeout_s=60)
    assert time.monotonic() - t0 < 30 and p.returncode == 2
    assert p.stop() == 2 and "robot ids must be 0..31" in p.output()
    assert p.argv == cli_argv(args)


def test_a_child_that_ignores_sigterm_is_killed(router_endpoint: str, session: object) -> None:
    key = "soccer/alive/launch-test/1"
    lines: list[str] = []
    p = Launched(["stubborn"], argv=[sys.executable, "-c", TOKEN, router_endpoint, key,
                                     "stubborn"], on_line=lines.append)
    assert p.wait_alive(session, key, timeout_s=30)
    t0 = time.monotonic()
    p.stop(timeout_s=1.0)
    assert p.killed and not p.alive() and time.monotonic() - t0 < 10
    assert "ignoring SIGTERM" in lines
