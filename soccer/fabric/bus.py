"""Zenoh plumbing shared by every service: config, key expressions, typed pub/sub.

Services never build key strings or JSON by hand: they use `keys` and the typed
helpers here over `soccer.kernel.messages`. Multicast scouting is off by default; services
connect to explicit endpoints (default `tcp/127.0.0.1:7447`).
"""

from __future__ import annotations

import json
import logging
import re
import socket
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import zenoh

from soccer.kernel.messages import MAX_ROBOTS, Goal, Message, MessageError, decode, encode

log = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
JSON = zenoh.Encoding.APPLICATION_JSON

M = TypeVar("M", bound=Message)


class keys:  # noqa: N801 - a namespace of key-expression helpers
    """Every key expression of docs/architecture.md §3, in one place."""

    ROOT = "soccer"
    BALL = "soccer/ball"
    ESTOP = "soccer/estop"
    TRUTH = "soccer/sim/truth"
    RADIO_STATS = "soccer/radio/stats"
    ALL_POSES = "soccer/robot/*/pose"
    ALL_GOALS = "soccer/robot/*/goal"
    ALL_CMDS = "soccer/robot/*/cmd"
    ALL_TELEMETRY = "soccer/robot/*/telemetry"
    ALL_FEEDBACK = "soccer/robot/*/feedback"
    ALL_ALIVE = "soccer/alive/**"
    ALL_DETECTIONS = "soccer/vision/*/detections"
    ALL_CMD_BATCHES = "soccer/control/*/cmds"
    ALL_INTENTS = "soccer/control/*/intent"
    DERIVED = b"derived"
    """Attachment of a per-robot `pose`/`cmd` derived from a `detections`/`cmds` message
    (published after it, for tools): the hot-path consumers skip these."""

    @staticmethod
    def detections(camera: int) -> str:
        """One camera's `DetectionFrame`s."""
        return f"soccer/vision/{int(camera)}/detections"

    @staticmethod
    def cmd_batch(instance: str) -> str:
        """One control instance's `CmdBatch` per tick."""
        return f"soccer/control/{instance}/cmds"

    @staticmethod
    def intent(instance: str) -> str:
        """One control instance's `Intent` (its robots' carrots) per tick."""
        return f"soccer/control/{instance}/intent"

    @staticmethod
    def robot(robot_id: int, topic: str) -> str:
        return f"soccer/robot/{int(robot_id)}/{topic}"

    @staticmethod
    def pose(robot_id: int) -> str:
        return keys.robot(robot_id, "pose")

    @staticmethod
    def goal(robot_id: int) -> str:
        return keys.robot(robot_id, "goal")

    @staticmethod
    def cmd(robot_id: int) -> str:
        return keys.robot(robot_id, "cmd")

    @staticmethod
    def telemetry(robot_id: int) -> str:
        return keys.robot(robot_id, "telemetry")

    @staticmethod
    def feedback(robot_id: int) -> str:
        return keys.robot(robot_id, "feedback")

    @staticmethod
    def frame(camera: int) -> str:
        return f"soccer/vision/{int(camera)}/frame"

    ALL_UNIDENTIFIED = "soccer/vision/*/unidentified"

    @staticmethod
    def unidentified(camera: int) -> str:
        """Robots vision saw without an id (`UnidentifiedRobots`), one message a frame."""
        return f"soccer/vision/{int(camera)}/unidentified"

    @staticmethod
    def snapshot(camera: int) -> str:
        """Queryable of the vision service: its latest camera frame as PNG (the attachment
        is the frame's `FrameHeader`), e.g. for the dashboard's /calibrate page."""
        return f"soccer/vision/{int(camera)}/snapshot"

    @staticmethod
    def alive(service: str, instance: str) -> str:
        return f"soccer/alive/{service}/{instance}"

    @staticmethod
    def claim(robot_id: int) -> str:
        """Liveliness key a control instance holds for each robot it drives."""
        return f"soccer/alive/control-robot/{int(robot_id)}"

    @staticmethod
    def claim_holder(robot_id: int, instance: str) -> str:
        """Second claim token naming the holder: resolves two instances started at once."""
        return f"soccer/alive/control-robot/{int(robot_id)}/{instance}"

    @staticmethod
    def robot_id_of(key: str) -> int:
        """`soccer/robot/7/pose` -> 7; ValueError on anything else."""
        parts = str(key).split("/")
        if len(parts) < 4 or parts[0] != "soccer" or parts[1] != "robot":
            raise ValueError(f"not a robot key: {key!r}")
        return int(parts[2])


_HANDED_OUT: set[tuple[int, int]] = set()
_HANDED_OUT_LOCK = threading.Lock()


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A currently free localhost port (TCP by default; socket.SOCK_DGRAM for UDP), for
    benches and tests that start their own router and services; never one this process
    has handed out before. Zenoh sessions retry their endpoints for ever, so a session or
    process left over from an earlier run would otherwise join a later, unrelated router
    that happens to get the same port (and bring its state: tokens, subscriptions)."""
    with _HANDED_OUT_LOCK:
        for _ in range(64):
            with socket.socket(socket.AF_INET, kind) as s:
                s.bind(("127.0.0.1", 0))
                port = int(s.getsockname()[1])
            if (kind, port) not in _HANDED_OUT:
                _HANDED_OUT.add((kind, port))
                return port
    raise OSError("no localhost port that was not handed out before")


def make_config(
    connect: Sequence[str] = (DEFAULT_ENDPOINT,),
    listen: Sequence[str] = (),
    mode: str = "peer",
    multicast_scouting: bool = False,
) -> zenoh.Config:
    """A Zenoh config with explicit endpoints and (by default) no multicast scouting."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:  # an empty list would stop a peer from being reachable by its peers
        cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    if mode != "router":
        # keep retrying the router instead of failing when it is not up yet
        cfg.insert_json5("connect/timeout_ms", json.dumps(-1))
        cfg.insert_json5("connect/exit_on_failure", json.dumps(False))
    return cfg


def open_session(
    connect: Sequence[str] = (DEFAULT_ENDPOINT,),
    listen: Sequence[str] = (),
    mode: str = "peer",
    multicast_scouting: bool = False,
) -> zenoh.Session:
    return zenoh.open(make_config(connect, listen, mode, multicast_scouting))


def put(
    session: zenoh.Session,
    key: str,
    msg: Message,
    *,
    priority: zenoh.Priority | None = None,
    express: bool | None = None,
    congestion_control: zenoh.CongestionControl | None = None,
) -> None:
    """Publish `msg` as JSON. `congestion_control=BLOCK` for bursts that must all arrive
    (zenoh's default, DROP, sheds samples when the link's queue is full)."""
    session.put(
        key, encode(msg), encoding=JSON, priority=priority, express=express,
        congestion_control=congestion_control,
    )


class Publisher(Generic[M]):
    """A declared publisher of one message type."""

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        *,
        priority: zenoh.Priority | None = None,
        express: bool | None = None,
        congestion_control: zenoh.CongestionControl | None = None,
    ) -> None:
        self.key = key
        self._pub = session.declare_publisher(
            key,
            encoding=JSON,
            priority=priority,
            express=express,
            congestion_control=congestion_control,
        )

    def put(self, msg: M) -> None:
        self._pub.put(encode(msg))

    def undeclare(self) -> None:
        self._pub.undeclare()


@dataclass
class DecodeStats:
    received: int = 0
    rejected: int = 0


def subscribe(
    session: zenoh.Session,
    key: str,
    cls: type[M],
    callback: Callable[[str, M], None],
    stats: DecodeStats | None = None,
) -> zenoh.Subscriber[None]:
    """Subscribe with a callback(key, message); invalid payloads are logged and counted."""
    st = stats if stats is not None else DecodeStats()

    def on_sample(sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        st.received += 1
        try:
            msg = decode(cls, sample.payload.to_bytes())
        except MessageError as exc:
            st.rejected += 1
            log.warning("dropped payload on %s: %s", sample.key_expr, exc)
            return
        try:
            callback(str(sample.key_expr), msg)
        except Exception:  # a handler bug must not kill zenoh's callback thread silently
            log.exception("handler failed for %s", sample.key_expr)

    return session.declare_subscriber(key, on_sample)


def query(
    session: zenoh.Session, selector: str, cls: type[M], timeout_s: float = 2.0
) -> list[tuple[str, M]]:
    """A Zenoh `get`; returns the valid replies, logs the rest."""
    out: list[tuple[str, M]] = []
    for reply in session.get(selector, timeout=timeout_s):
        if reply.ok is None:
            log.warning("query %s: error reply", selector)
            continue
        try:
            out.append((str(reply.ok.key_expr), decode(cls, reply.ok.payload.to_bytes())))
        except MessageError as exc:
            log.warning("query %s: %s", selector, exc)
    return out


def alive_tokens(
    session: zenoh.Session, key: str = keys.ALL_ALIVE, timeout_s: float = 1.0
) -> list[str]:
    """Key expressions of the live liveliness tokens matching `key`."""
    found = []
    for reply in session.liveliness().get(key, timeout=timeout_s):
        if reply.ok is not None:
            found.append(str(reply.ok.key_expr))
    return found


def alive_snapshot(session: zenoh.Session, key: str, settle_s: float = 0.5) -> set[str]:
    """Live liveliness tokens matching `key`, collected for `settle_s` seconds.

    Uses a liveliness subscriber with history (reported on declaration) plus a get.
    Right after `zenoh.open` a single liveliness `get` can come back empty although
    tokens exist (seen with zenoh 1.10 in peer mode); the history subscriber does not.
    """
    seen: set[str] = set()
    lock = threading.Lock()

    def on_change(sample: zenoh.Sample) -> None:
        with lock:
            if sample.kind == zenoh.SampleKind.PUT:
                seen.add(str(sample.key_expr))
            else:
                seen.discard(str(sample.key_expr))

    sub = session.liveliness().declare_subscriber(key, on_change, history=True)
    try:
        found = set(alive_tokens(session, key, timeout_s=settle_s))
        deadline = time.monotonic() + settle_s
        while time.monotonic() < deadline:  # a bounded collection window, not a sync
            time.sleep(0.02)
    finally:
        sub.undeclare()
    with lock:
        return seen | found


def wait_alive(
    session: zenoh.Session, key: str, timeout_s: float = 10.0, poll_s: float = 0.1
) -> bool:
    """Wait until a liveliness token matching `key` exists (readiness), bounded."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if alive_tokens(session, key, timeout_s=min(1.0, max(0.05, deadline - time.monotonic()))):
            return True
        time.sleep(poll_s)
    return False


MAX_ID_SPEC_CHARS = 256
"""Longest id spec `parse_ids` reads (32 ids written one by one fit in 90 characters)."""
_ID_PART = re.compile(r"([0-9]+)(?:-([0-9]+))?")


def parse_ids(spec: str, max_id: int = MAX_ROBOTS - 1) -> list[int]:
    """'0-3,7,9-10' -> [0, 1, 2, 3, 7, 9, 10]; ValueError with the reason otherwise.

    Every part is checked (syntax, 0..max_id, start <= end) before any id is generated,
    so a hostile spec such as '0-99999999999' costs no more than a valid one: the work
    and memory are bounded by MAX_ID_SPEC_CHARS and max_id (docs/web.md).
    """
    if not isinstance(spec, str):
        raise ValueError(f"an id spec is a string such as '0-3,7', got {type(spec).__name__}")
    if len(spec) > MAX_ID_SPEC_CHARS:
        raise ValueError(f"id spec too long ({len(spec)} > {MAX_ID_SPEC_CHARS} characters)")
    ranges: list[tuple[int, int]] = []
    for part in spec.replace(" ", "").split(","):
        if not part:
            continue
        m = _ID_PART.fullmatch(part)
        if m is None:
            shown = part if len(part) <= 20 else part[:20] + "..."
            raise ValueError(
                f"bad id {shown!r}: use ids 0..{max_id} and ranges like 0-3, comma-separated"
            )
        lo = int(m.group(1))
        hi = lo if m.group(2) is None else int(m.group(2))
        if lo > hi:
            raise ValueError(f"bad id range {part!r}: start after end")
        if hi > max_id:
            raise ValueError(f"robot ids must be 0..{max_id}, got {part!r}")
        ranges.append((lo, hi))
    if not ranges:
        raise ValueError("no robot ids given")
    return sorted({i for lo, hi in ranges for i in range(lo, hi + 1)})


def close_quietly(objs: Iterable[Any]) -> None:
    for o in objs:
        try:
            o.undeclare()
        except Exception:  # noqa: BLE001 - shutdown path, best effort
            pass


def fetch_goals(
    session: zenoh.Session, robot_ids: list[int] | None = None, timeout_s: float = 2.0
) -> dict[int, Goal]:
    """Current goals from whoever serves them (late-join path); {} if nobody answers."""
    found: dict[int, Goal] = {}
    for _, goal in query(session, keys.ALL_GOALS, Goal, timeout_s=timeout_s):
        if robot_ids is None or goal.robot_id in robot_ids:
            found[goal.robot_id] = goal
    return found
