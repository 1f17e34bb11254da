"""The one service skeleton (soccer/fabric/runner.py) over a real router."""

from __future__ import annotations

import signal
import threading
import time

import pytest

from soccer.fabric import bus
from soccer.fabric.runner import Run, serve
from tests.conftest import wait_until


class Closable:
    def __init__(self, log: list[str], name: str) -> None:
        self.log, self.name = log, name

    def undeclare(self) -> None:
        self.log.append(self.name)


def test_announce_declares_liveliness_and_sets_ready_then_everything_is_withdrawn(
    router_endpoint: str, session: object
) -> None:
    key = bus.keys.alive("svc-test", "7")
    stop, ready = threading.Event(), threading.Event()
    closed: list[str] = []
    seen: dict[str, bool] = {}

    def body(run: Run) -> str:
        run.keep(Closable(closed, "a"))
        run.keep(Closable(closed, "b"))
        seen["before"] = bool(bus.alive_tokens(run.session, key, timeout_s=0.3))
        run.announce("svc-test ready")
        run.announce("twice")  # only the first counts
        while not run.wait(1.0):
            pass
        return "result"

    out: dict[str, str] = {}
    th = threading.Thread(
        target=lambda: out.setdefault(
            "r", serve([router_endpoint], "svc-test", "7", body, stop=stop, ready=ready)
        ),
        daemon=True,
    )
    th.start()
    assert ready.wait(10)
    assert bus.wait_alive(session, key, timeout_s=10)  # type: ignore[arg-type]
    stop.set()
    th.join(10)
    assert not th.is_alive() and out["r"] == "result"
    assert seen["before"] is False
    assert closed == ["b", "a"]  # reverse order of keep
    assert wait_until(lambda: not bus.alive_tokens(session, key, timeout_s=0.3), 10)  # type: ignore[arg-type]


def test_duration_bounds_the_run_and_signal_handlers_come_back(router_endpoint: str) -> None:
    before = signal.getsignal(signal.SIGTERM)
    seen: dict[str, object] = {}

    def body(run: Run) -> float:
        seen["handler"] = signal.getsignal(signal.SIGTERM)
        t0 = time.monotonic()
        while not run.wait(10.0):  # the deadline cuts the wait short
            pass
        return time.monotonic() - t0

    took = serve([router_endpoint], "svc-test", "8", body, duration_s=0.3)
    assert 0.25 <= took < 5.0
    assert seen["handler"] is not before  # SIGTERM set the stop event while it ran
    assert signal.getsignal(signal.SIGTERM) is before


def test_a_signal_stops_the_run(router_endpoint: str) -> None:
    import os

    def body(run: Run) -> bool:
        os.kill(os.getpid(), signal.SIGTERM)
        return run.stop.wait(10)

    assert serve([router_endpoint], "svc-test", "9", body) is True


def test_an_error_in_the_body_still_withdraws_what_was_kept(router_endpoint: str) -> None:
    closed: list[str] = []

    def body(run: Run) -> None:
        run.keep(Closable(closed, "sub"))
        run.announce()
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        serve([router_endpoint], "svc-test", "10", body)
    assert closed == ["sub"]
