"""Test helpers for end-to-end runs: a fault-injecting UDP proxy, output parsing, a recorder."""

from __future__ import annotations

import json
import re
import select
import socket
import threading
import time
from typing import Any

from soccer.radio import codec
from soccer.radio.faults import FaultConfig, FaultInjector


class FaultProxy:
    """radio --UDP--> [A] proxy [C] --UDP--> simbot, both directions through FaultInjectors.

    The radio is pointed at `port` (A); the simbot listens on `robot_port`. Counts are exact:
    the injectors count what they did; `down_with[id]` counts radio packets carrying robot id.
    """

    def __init__(self, robot_port: int, down: FaultConfig, up: FaultConfig, seed: int) -> None:
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.a.bind(("127.0.0.1", 0))
        self.port = self.a.getsockname()[1]
        self.c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.c.bind(("127.0.0.1", 0))
        self.robot = ("127.0.0.1", robot_port)
        self.down = FaultInjector(down, seed)
        self.up = FaultInjector(up, seed + 1)
        self.down_with: dict[int, int] = {}
        self.down_seqs: set[int] = set()
        self.radio_addr: tuple[str, int] | None = None
        self.forward = True
        self.last_down_t = 0.0  # wall time of the last packet forwarded to the robots
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self.a, self.c], [], [], 0.05)
            for s in r:
                data, addr = s.recvfrom(2048)
                if not self.forward:
                    continue
                now = time.monotonic()
                if s is self.a:
                    self.radio_addr = addr
                    pkt = codec.decode(data)
                    if isinstance(pkt, codec.CommandPacket):
                        self.down_seqs.add(pkt.seq)
                        for e in pkt.entries:
                            self.down_with[e.robot_id] = self.down_with.get(e.robot_id, 0) + 1
                    for _, p in self.down.apply(data, now):
                        self.c.sendto(p, self.robot)
                        self.last_down_t = time.time()
                elif self.radio_addr is not None:
                    for _, p in self.up.apply(data, now):
                        self.a.sendto(p, self.radio_addr)

    def close(self) -> None:
        self._stop.set()
        self._t.join(2)
        self.a.close()
        self.c.close()


def final_json(output: str, prefix: str) -> dict[str, Any]:
    m = re.findall(rf"^{re.escape(prefix)} (.*)$", output, re.M)
    assert m, f"no {prefix!r} line in output:\n{output[-2000:]}"
    return json.loads(m[-1])


class Recorder:
    """Collects messages from a subscription (thread-safe list)."""

    def __init__(self) -> None:
        self.items: list[Any] = []
        self.lock = threading.Lock()

    def __call__(self, key: str, msg: Any) -> None:
        with self.lock:
            self.items.append(msg)

    def snapshot(self) -> list[Any]:
        with self.lock:
            return list(self.items)
