"""Record every `soccer/**` topic to an MCAP file, and replay one back onto Zenoh.

The file opens in Foxglove: one MCAP channel per key expression (for example
`soccer/robot/0/telemetry`), message encoding `json`, and one `jsonschema` schema per
message type, generated from `soccer.kernel.messages` (so `Telemetry`, `Cmd`, `Pose`, ...).
`log_time` is when the recorder received the sample and `publish_time` the sender's own
stamp (`t_sent`, `t_issue`, `t`, ... of the message, else the log time), both in
nanoseconds of the wall clock (Unix epoch).

Raw camera frames are big (1280x1024 BGR is 3.9 MB) and are left out unless asked
for (`frames=True`); then each frame is stored as a Foxglove `foxglove.RawImage`
JSON message (pixels base64) with the original frame header beside it, which replay
turns back into a raw frame with its header attachment.

Goal clears (Zenoh DELETE samples) are not recorded. A payload on an unknown topic is
recorded schemaless (`json` if it parses as JSON, else raw bytes).

Replay publishes the messages back in log-time order with the original gaps between
them (divided by `speed`); the payloads are republished byte for byte, so their stamps
are the recorded ones. MCAP keeps no Zenoh attachment, so when a recording holds
detection frames (command batches), replay marks its per-robot `pose` (`cmd`) as derived
again (`keys.DERIVED`), as vision (control) did: control (radio) then reads each frame
(batch) once, not twice.
"""

from __future__ import annotations

import base64
import json
import logging
import queue
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from soccer.kernel.messages import MESSAGE_TYPES, FrameHeader, Message

log = logging.getLogger(__name__)

# Key expressions the recorder subscribes to: everything under `soccer/` except the raw
# frames (`soccer/vision/{camera}/frame`), which would otherwise be shipped to the
# recorder at 60 x 3.9 MB/s even when dropped. Zenoh has no "all but" expression, so
# four-chunk keys are covered per second chunk: `soccer/robot/{id}/{topic}`, a camera's
# detection frames and a control instance's command batches;
# a new four-chunk topic elsewhere needs adding here (tests/tools/test_record.py checks
# the catalogue of docs/topics.md). Liveliness tokens (`soccer/alive/**`) are not samples.
RECORD_KEYS = (
    "soccer/*",
    "soccer/*/*",
    "soccer/*/*/*/*/**",
    "soccer/robot/*/*",
    "soccer/vision/*/detections",
    "soccer/vision/*/unidentified",
    "soccer/control/*/cmds",
)
FRAME_KEYS = "soccer/vision/*/frame"

# The sender's own stamp per message type, used as MCAP publish_time.
STAMP_FIELDS: dict[str, str] = {
    "Pose": "t_sent",
    "Ball": "t_sent",
    "DetectionFrame": "t_sent",
    "UnidentifiedRobots": "t_sent",
    "CmdBatch": "t_issue",
    "Goal": "t_set",
    "Cmd": "t_issue",
    "Telemetry": "t",
    "Truth": "t",
    "Estop": "t",
    "Feedback": "t",
    "RadioStats": "t",
}

RAW_IMAGE_SCHEMA: dict[str, Any] = {
    "title": "foxglove.RawImage",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "frame_id": {"type": "string"},
        "width": {"type": "integer"},
        "height": {"type": "integer"},
        "encoding": {"type": "string"},
        "step": {"type": "integer"},
        "data": {"type": "string", "contentEncoding": "base64"},
        "header": FrameHeader.model_json_schema(),
    },
}


def message_type(key: str) -> type[Message] | None:
    """The schema of a topic by its key expression (docs/architecture.md §3), None if unknown."""
    parts = key.split("/")
    if len(parts) == 4 and parts[:2] == ["soccer", "robot"]:
        return {
            "pose": MESSAGE_TYPES["pose"],
            "goal": MESSAGE_TYPES["goal"],
            "cmd": MESSAGE_TYPES["cmd"],
            "telemetry": MESSAGE_TYPES["telemetry"],
            "feedback": MESSAGE_TYPES["feedback"],
        }.get(parts[3])
    if len(parts) == 4 and parts[0] == "soccer" and parts[1:4:2] == ["vision", "detections"]:
        return MESSAGE_TYPES["detectionframe"]
    if len(parts) == 4 and parts[0] == "soccer" and parts[1:4:2] == ["vision", "unidentified"]:
        return MESSAGE_TYPES["unidentifiedrobots"]
    if len(parts) == 4 and parts[0] == "soccer" and parts[1:4:2] == ["control", "cmds"]:
        return MESSAGE_TYPES["cmdbatch"]
    return {
        "soccer/ball": MESSAGE_TYPES["ball"],
        "soccer/estop": MESSAGE_TYPES["estop"],
        "soccer/sim/truth": MESSAGE_TYPES["truth"],
        "soccer/radio/stats": MESSAGE_TYPES["radiostats"],
    }.get(key)


def is_frame_key(key: str) -> bool:
    parts = key.split("/")
    return len(parts) == 4 and parts[:2] == ["soccer", "vision"] and parts[3] == "frame"


def publish_time_ns(cls: type[Message] | None, payload: bytes, log_time_ns: int) -> int:
    """The sender's stamp of a JSON payload in ns, or `log_time_ns` when it has none."""
    name = STAMP_FIELDS.get(cls.__name__) if cls is not None else None
    if name is None:
        return log_time_ns
    try:
        value = json.loads(payload).get(name)
    except (ValueError, AttributeError):
        return log_time_ns
    if isinstance(value, int | float) and value >= 0:
        return int(round(float(value) * 1e9))
    return log_time_ns


def frame_to_raw_image(header: FrameHeader, pixels: bytes) -> bytes:
    """A raw frame as `foxglove.RawImage` JSON, with our header kept beside it."""
    channels = 3 if header.pixel_format == "bgr8" else 1
    ns = int(round(header.t_capture * 1e9))
    doc = {
        "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
        "frame_id": f"camera{header.camera}",
        "width": header.width,
        "height": header.height,
        "encoding": "bgr8" if channels == 3 else "mono8",
        "step": header.width * channels,
        "data": base64.b64encode(pixels).decode("ascii"),
        "header": header.model_dump(),
    }
    return json.dumps(doc).encode()


def raw_image_to_frame(data: bytes) -> tuple[bytes, bytes]:
    """Inverse of `frame_to_raw_image`: (header JSON for the attachment, pixels)."""
    doc = json.loads(data)
    header = FrameHeader.model_validate(doc["header"])
    return header.model_dump_json().encode(), base64.b64decode(doc["data"])


class McapRecorder:
    """Writes samples to an MCAP file; one channel per key, one schema per type.

    Not thread-safe by itself; `record` feeds it from one writer thread.
    """

    def __init__(self, path: Path | str) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="soccer-host record")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._closed = False

    def _schema_id(self, name: str, schema: dict[str, Any]) -> int:
        if name not in self._schemas:
            self._schemas[name] = self._writer.register_schema(
                name=name, encoding="jsonschema", data=json.dumps(schema).encode()
            )
        return self._schemas[name]

    def _channel_id(self, key: str, payload: bytes) -> int:
        if key in self._channels:
            return self._channels[key]
        cls = message_type(key)
        if is_frame_key(key):
            sid, enc = self._schema_id("foxglove.RawImage", RAW_IMAGE_SCHEMA), "json"
        elif cls is not None:
            sid, enc = self._schema_id(cls.__name__, cls.model_json_schema()), "json"
        else:
            sid = 0
            try:
                json.loads(payload)
                enc = "json"
            except ValueError:
                enc = "application/octet-stream"
        self._channels[key] = self._writer.register_channel(
            topic=key, message_encoding=enc, schema_id=sid
        )
        return self._channels[key]

    def write(
        self, key: str, payload: bytes, log_time_ns: int, attachment: bytes | None = None
    ) -> None:
        """Add one sample. Frames need their header (the Zenoh attachment)."""
        if is_frame_key(key):
            try:
                header = FrameHeader.model_validate_json(attachment or b"")
            except ValueError as exc:
                log.warning("record: dropped frame on %s without a valid header: %s", key, exc)
                return
            payload = frame_to_raw_image(header, payload)
            pub_ns = int(round(header.t_capture * 1e9))
        else:
            pub_ns = publish_time_ns(message_type(key), payload, log_time_ns)
        cid = self._channel_id(key, payload)
        seq = self.counts.get(key, 0)
        self._writer.add_message(
            channel_id=cid, log_time=log_time_ns, data=payload, publish_time=pub_ns, sequence=seq
        )
        self.counts[key] = seq + 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.finish()
            self._file.close()


@dataclass
class RecordResult:
    path: Path
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def record(
    session: Any,
    path: Path | str,
    *,
    frames: bool = False,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
) -> RecordResult:
    """Record until `stop` is set or `duration_s` passes; returns per-topic counts."""
    import zenoh

    stop = stop or threading.Event()
    q: queue.SimpleQueue[tuple[str, bytes, int, bytes | None] | None] = queue.SimpleQueue()

    def on_sample(sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        att = sample.attachment.to_bytes() if sample.attachment is not None else None
        q.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns(), att))

    rec = McapRecorder(path)

    def drain() -> None:
        while True:
            item = q.get()
            if item is None:
                return
            try:
                rec.write(*item)
            except Exception:  # a bad sample must not end the recording
                log.exception("record: could not write a sample on %s", item[0])

    writer = threading.Thread(target=drain, name="mcap-writer", daemon=True)
    writer.start()
    key_exprs = list(RECORD_KEYS) + ([FRAME_KEYS] if frames else [])
    subs = [session.declare_subscriber(k, on_sample) for k in key_exprs]
    token = session.liveliness().declare_token("soccer/alive/record/0")
    if ready is not None:
        ready.set()
    try:
        stop.wait(duration_s)
    finally:
        token.undeclare()
        for s in subs:
            s.undeclare()
        q.put(None)
        writer.join()
        rec.close()
    return RecordResult(Path(path), dict(rec.counts))


@dataclass(frozen=True)
class Recorded:
    """One message read back from a recording."""

    topic: str
    schema: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def read_messages(path: Path | str) -> Iterator[Recorded]:
    """Every message of an MCAP file in log-time order."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, msg in reader.iter_messages(log_time_order=True):
            yield Recorded(
                topic=channel.topic,
                schema=schema.name if schema is not None else "",
                log_time_ns=msg.log_time,
                publish_time_ns=msg.publish_time,
                data=msg.data,
            )


def summary_counts(path: Path | str) -> dict[str, int]:
    """Message count per topic, from the file's statistics record."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        counts: dict[str, int] = {}
        for m in read_messages(path):
            counts[m.topic] = counts.get(m.topic, 0) + 1
        return counts
    by_id = {cid: ch.topic for cid, ch in summary.channels.items()}
    return {by_id[cid]: n for cid, n in summary.statistics.channel_message_counts.items()}
