"""The transport floor of `soccer-host bench loop`: the same messages, no control.

An echo process (`python -m soccer.tools.bench.floor ENDPOINT N`) subscribes to N pose-shaped
messages a frame and, when the frame's last one arrives, puts N command-shaped replies,
without decoding, predicting or encoding anything. The bench sends the same bursts at the
same rate as in the real run and times pose published -> reply received exactly as it
times pose -> cmd. What is left is Zenoh, the Python binding's put and callback costs and
the operating system's wake-ups: no control service can be faster than this on the
machine, which is what the p99 target has to be read against.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from soccer.fabric import bus
from soccer.kernel.messages import Pose, cmd_json, encode

PING = "soccer/bench/floor/{}/pose"
PONG = "soccer/bench/floor/{}/cmd"


def pose_bursts(
    pubs: list[Any], rate_hz: float, frames: int, y0: float = 0.0
) -> Iterator[tuple[int, float, list[float]]]:
    """Play vision: frame k's poses of every robot in one burst at start + k / rate_hz
    (robot i at (0, y0 + 0.1 i)), stamped `t_capture` and `t_sent`; yields
    (k, t_capture, [t_sent per robot]) after each burst."""
    period = 1.0 / rate_hz
    start = time.monotonic()
    for k in range(frames):
        due = start + k * period
        now = time.monotonic()
        if now < due:
            time.sleep(due - now)
        t_cap = time.time()
        stamps = []
        for i, pub in enumerate(pubs):
            t_sent = time.time()
            pub.put(encode(Pose(robot_id=i, x=0.0, y=y0 + 0.1 * i, theta=0.0, t_capture=t_cap,
                                t_sent=t_sent, camera=0, frame=k, confidence=1.0)))
            stamps.append(t_sent)
        yield k, t_cap, stamps


def echo_main(endpoint: str, n: int) -> None:
    """Run the echo until killed (the bench stops it)."""
    import zenoh

    with bus.open_session([endpoint]) as s:
        pubs = [s.declare_publisher(PONG.format(i), encoding=bus.JSON,
                                    priority=zenoh.Priority.REAL_TIME) for i in range(n)]
        frame = [0]

        def on_ping(sample: zenoh.Sample) -> None:
            i = int(str(sample.key_expr).split("/")[3])
            if i != n - 1:
                return
            # the frame number is the only thing the bench needs back: cut it out, no decode
            raw = sample.payload.to_bytes()
            k = raw.find(b'"frame":')
            frame[0] = int(raw[k + 8:raw.find(b",", k)]) if k >= 0 else frame[0] + 1
            t = time.time()
            for j in range(n):
                pubs[j].put(cmd_json(j, frame[0], 0.0, 0.0, 0.0, 0.0, t, float(frame[0]), False))

        sub = s.declare_subscriber(PING.format("*"), on_ping)
        token = s.liveliness().declare_token(bus.keys.alive("bench-echo", str(n)))
        print("echo ready", flush=True)
        try:
            threading.Event().wait()
        finally:
            token.undeclare()
            sub.undeclare()


def measure_floor(
    session: Any, endpoint: str, n: int, rate_hz: float, seconds: float, tmp: Path,
    spawn: Callable[[list[str], Path], Any], stop: Callable[[Any], None],
) -> dict[str, Any]:
    """Latency pose -> reply through the echo (ms): p50, p99, max."""
    echo = spawn(["-m", "soccer.tools.bench.floor", endpoint, str(n)], tmp / f"echo-{n}.log")
    received: dict[tuple[int, int], float] = {}
    lock = threading.Lock()

    def on_pong(sample: Any) -> None:
        t_rx = time.time()
        d = json.loads(sample.payload.to_bytes())
        with lock:
            received.setdefault((int(d["robot_id"]), int(d["seq"])), t_rx)

    sub = session.declare_subscriber(PONG.format("*"), on_pong)
    pubs = [session.declare_publisher(PING.format(i), encoding=bus.JSON) for i in range(n)]
    sent: list[tuple[int, int, float]] = []
    try:
        if not bus.wait_alive(session, bus.keys.alive("bench-echo", str(n)), timeout_s=20):
            raise RuntimeError(f"echo did not start; see {tmp / f'echo-{n}.log'}")
        warmup = 1.0
        for k, _t_cap, stamps in pose_bursts(pubs, rate_hz, int((warmup + seconds) * rate_hz)):
            if k >= warmup * rate_hz:
                sent.extend((i, k, ts) for i, ts in enumerate(stamps))
        time.sleep(0.2)  # let the last replies arrive (bounded, measurement only)
    finally:
        sub.undeclare()
        for p in pubs:
            p.undeclare()
        stop(echo)
    with lock:
        got = dict(received)
    lat = np.asarray([got[(i, f)] - ts for i, f, ts in sent if (i, f) in got]) * 1e3
    return {
        "robots": n, "sent": len(sent), "answered": int(lat.size),
        "latency_ms": {
            "p50": float(np.percentile(lat, 50)) if lat.size else float("nan"),
            "p99": float(np.percentile(lat, 99)) if lat.size else float("nan"),
            "max": float(lat.max(initial=0.0)),
        },
    }


if __name__ == "__main__":
    echo_main(sys.argv[1], int(sys.argv[2]))
