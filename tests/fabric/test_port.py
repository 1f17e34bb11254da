"""One bus port, two adapters: the same contract over real Zenoh and in memory."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest

from soccer.fabric import bus as zbus
from soccer.fabric.memory_bus import MemoryBus
from soccer.fabric.port import Bus, Sample
from soccer.fabric.zenoh_bus import ZenohBus
from tests.conftest import wait_until


@pytest.fixture(params=["memory", "zenoh"])
def port(request: pytest.FixtureRequest) -> Iterator[Bus]:
    if request.param == "memory":
        yield MemoryBus()
        return
    endpoint = request.getfixturevalue("router_endpoint")
    with zbus.open_session([endpoint]) as s:
        yield ZenohBus(s)


def test_publish_subscribe_with_wildcards_attachments_and_deletes(port: Bus) -> None:
    got: list[Sample] = []
    lock = threading.Lock()

    def on(s: Sample) -> None:
        with lock:
            got.append(s)

    sub = port.subscribe("soccer/robot/*/pose", on)
    other = port.subscribe("soccer/vision/**", on)
    pub = port.publisher("soccer/robot/3/pose", priority="real_time")
    ready = port.publisher("soccer/vision/0/detections")
    # zenoh routes a new subscription asynchronously: put until the first one arrives
    assert wait_until(lambda: ready.put(b"{}") or any(
        s.key == "soccer/vision/0/detections" for s in got), 10, 0.05)
    pub.put(b'{"a":1}', attachment=b"derived")
    port.put("soccer/robot/4/cmd", b"x")  # matches neither
    port.delete("soccer/robot/5/pose")
    assert wait_until(lambda: len([s for s in got if s.key.startswith("soccer/robot")]) >= 2, 10)
    sub.undeclare()
    other.undeclare()
    robot = [s for s in got if s.key.startswith("soccer/robot")]
    assert robot[0] == Sample("soccer/robot/3/pose", b'{"a":1}', "put", b"derived")
    assert (robot[1].key, robot[1].kind) == ("soccer/robot/5/pose", "delete")
    assert len(robot) == 2


def test_query_a_queryable_and_liveliness(port: Bus) -> None:
    q = port.queryable("soccer/robot/*/goal", lambda sel: [("soccer/robot/1/goal", b"{}")])
    tok = port.token("soccer/alive/test/a")
    try:
        assert wait_until(lambda: bool(port.query("soccer/robot/*/goal", 1.0)), 10)
        assert port.query("soccer/robot/*/goal", 1.0) == [("soccer/robot/1/goal", b"{}")]
        assert port.query("soccer/nothing", 0.2) == []
        # a token reaches the router asynchronously too: wait until it is listed
        assert wait_until(lambda: "soccer/alive/test/a" in port.alive("soccer/alive/**", 0.3), 10)
    finally:
        tok.undeclare()
        q.undeclare()
    assert wait_until(lambda: "soccer/alive/test/a" not in port.alive("soccer/alive/**", 0.2), 10)
