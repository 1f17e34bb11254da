"""The transport floor of `soccer-host bench loop`: one message in, one answer out.

An echo process (`python -m soccer.tools.bench.floor ENDPOINT N`) subscribes to one
message a frame, shaped and sized like an N-robot `DetectionFrame` (about 1.7 kB for 22
robots), and answers each with one message the size of an N-robot `CmdBatch`, without
decoding, predicting or encoding anything (it cuts the frame number out of the bytes).
The bench sends the same frames at the same rate as in the real run, through the same
router, and times frame published -> answer received exactly as it times frame -> batch.
What is left is Zenoh, the Python binding's put and callback costs and the operating
system's wake-ups: no control service can be faster than this on the machine, which is
what the pipeline's latency is read against (docs/topics.md).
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
from soccer.kernel.fastcodec import codec
from soccer.kernel.messages import Cmd, CmdBatch, DetectedBall, DetectedRobot, DetectionFrame

PING = "soccer/bench/floor/{}/frame"
PONG = "soccer/bench/floor/{}/answer"
"""Keys of the floor's message and answer, per robot count (the echo of an N-robot run)."""
FRAME = codec(DetectionFrame)
_Robot, _Ball = codec(DetectedRobot).struct, codec(DetectedBall).struct


def frame_struct(n: int, k: int, t_capture: float, t_sent: float, y0: float = 0.0) -> Any:
    """Frame k of the bench's camera (a `DetectionFrame` struct): robot i at
    (0, y0 + 0.1 i), the ball at (1, 0)."""
    robots = [_Robot(robot_id=i, x=0.0, y=y0 + 0.1 * i, theta=0.0, confidence=1.0)
              for i in range(n)]
    return FRAME.struct(camera=0, frame=k, t_capture=t_capture, t_sent=t_sent,
                        robots=robots, ball=_Ball(x=1.0, y=0.0))


def frames(
    send: Callable[[Any], None], n: int, rate_hz: float, count: int, y0: float = 0.0,
) -> Iterator[tuple[int, float, float]]:
    """Play vision's camera: frame k at start + k / rate_hz, stamped `t_capture` and
    `t_sent` and handed to `send(frame)`; yields (k, t_capture, t_sent) after each."""
    period = 1.0 / rate_hz
    start = time.monotonic()
    for k in range(count):
        due = start + k * period
        now = time.monotonic()
        if now < due:
            time.sleep(due - now)
        t_cap = time.time()
        t_sent = time.time()
        send(frame_struct(n, k, t_cap, t_sent, y0))
        yield k, t_cap, t_sent


def answer_size(n: int) -> int:
    """Bytes of an n-robot `CmdBatch` (what control answers a frame with)."""
    c = Cmd(robot_id=0, seq=123456, omega_left=-12.345678901234, omega_right=23.456789012345,
            v=0.123456789012345, omega=-1.23456789012345, t_issue=1.7e9 + 0.123456,
            t_capture=1.7e9 + 0.0123456, stop=False)
    b = CmdBatch(instance=f"bench{n}", t_issue=c.t_issue, cmds=[c] * n)
    return len(b.model_dump_json())


def echo_main(endpoint: str, n: int) -> None:
    """Run the echo until killed (the bench stops it)."""
    import zenoh

    pad = answer_size(n)
    with bus.open_session([endpoint]) as s:
        pub = s.declare_publisher(
            PONG.format(n), encoding=bus.JSON, priority=zenoh.Priority.REAL_TIME
        )

        def on_ping(sample: zenoh.Sample) -> None:
            # the frame number is the only thing the bench needs back: cut it out, no decode
            raw = sample.payload.to_bytes()
            k = raw.find(b'"frame":')
            head = b'{"frame":' + raw[k + 8:raw.find(b",", k)] + b',"pad":"'
            pub.put(head + b"x" * max(0, pad - len(head) - 2) + b'"}')

        sub = s.declare_subscriber(PING.format(n), on_ping)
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
    """Latency frame -> answer through the echo (ms): p50, p99, max."""
    echo = spawn(["-m", "soccer.tools.bench.floor", endpoint, str(n)], tmp / f"echo-{n}.log")
    received: dict[int, float] = {}
    lock = threading.Lock()

    def on_pong(sample: Any) -> None:
        t_rx = time.time()
        k = int(json.loads(sample.payload.to_bytes())["frame"])
        with lock:
            received.setdefault(k, t_rx)

    sub = session.declare_subscriber(PONG.format(n), on_pong)
    pub = session.declare_publisher(PING.format(n), encoding=bus.JSON)
    sent: list[tuple[int, float]] = []
    try:
        if not bus.wait_alive(session, bus.keys.alive("bench-echo", str(n)), timeout_s=20):
            raise RuntimeError(f"echo did not start; see {tmp / f'echo-{n}.log'}")
        warmup = 1.0
        size = 0

        def send(frame: Any) -> None:
            nonlocal size
            payload = FRAME.encode(frame)
            size = len(payload)
            pub.put(payload)

        for k, _t_cap, t_sent in frames(send, n, rate_hz, int((warmup + seconds) * rate_hz)):
            if k >= warmup * rate_hz:
                sent.append((k, t_sent))
        time.sleep(0.2)  # let the last replies arrive (bounded, measurement only)
    finally:
        sub.undeclare()
        pub.undeclare()
        stop(echo)
    with lock:
        got = dict(received)
    lat = np.asarray([got[k] - ts for k, ts in sent if k in got]) * 1e3
    return {
        "robots": n, "sent": len(sent), "answered": int(lat.size),
        "message_bytes": size, "answer_bytes": answer_size(n),
        "latency_ms": {
            "p50": float(np.percentile(lat, 50)) if lat.size else float("nan"),
            "p99": float(np.percentile(lat, 99)) if lat.size else float("nan"),
            "max": float(lat.max(initial=0.0)),
        },
    }


if __name__ == "__main__":
    echo_main(sys.argv[1], int(sys.argv[2]))
