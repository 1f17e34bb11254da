"""The one schema module: every message that crosses a process boundary.

Field names, units and meanings are the public contract of docs/architecture.md §3:
SI units (m, rad, s, rad/s), field frame x along the field, y left, theta CCW
wrapped to (-pi, pi]. Stamps (`t_capture`, `t_sent`, `t_issue`, `t`) are wall-clock
seconds (`time.time()`); only differences matter across hosts.

Every model rejects unknown fields and non-finite numbers. Encoding is JSON
(`encode`/`decode`), so any Zenoh client in any language can read the payloads.
Raw camera frames are the one exception (binary, see `FrameHeader`).

The hot path (a camera's `DetectionFrame` in, a tick's `CmdBatch` out, telemetry) uses
`soccer.kernel.fastcodec.codec(cls)`: msgspec structs generated from these models (same
fields, order, defaults and bounds), 4-7x faster than pydantic for the same JSON
(docs/topics.md, "Codecs"). The models stay the one definition; `soccer-host schemas` prints
theirs.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

__all__ = [
    "MAX_ROBOTS",
    "CONTROLLERS",
    "ROBOT_STATES",
    "Message",
    "Pose2D",
    "PoseError",
    "Command",
    "Pose",
    "Ball",
    "DetectedRobot",
    "DetectedBall",
    "DetectionFrame",
    "CmdBatch",
    "IntentRobot",
    "Intent",
    "Goal",
    "Cmd",
    "Telemetry",
    "TruthRobot",
    "TruthBall",
    "Truth",
    "Estop",
    "Feedback",
    "RadioRobotStats",
    "RadioStats",
    "FrameHeader",
    "MessageError",
    "encode",
    "decode",
    "MESSAGE_TYPES",
    "json_schemas",
]

MAX_ROBOTS = 32
"""Robot ids are small integers 0..31 (docs/architecture.md §3)."""

CONTROLLERS = ("pid", "fuzzy", "pfc", "pfc-delay", "kanayama")
ROBOT_STATES = ("idle", "tracking", "holding", "stale", "estop", "blocked")

RobotId = Annotated[int, Field(ge=0, lt=MAX_ROBOTS, description="robot id, 0..31")]
Stamp = Annotated[float, Field(ge=0.0, description="wall-clock time, s (time.time())")]
ControllerName = Literal["pid", "fuzzy", "pfc", "pfc-delay", "kanayama"]
RobotState = Literal["idle", "tracking", "holding", "stale", "estop", "blocked"]


class MessageError(ValueError):
    """A payload that is not a valid message; the text says why."""


class Message(BaseModel):
    """Base: strict, frozen, finite numbers only, unknown fields rejected."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, strict=False, validate_default=True
    )


class Pose2D(Message):
    x: float = Field(description="m")
    y: float = Field(description="m")
    theta: float = Field(description="rad, (-pi, pi]")


class PoseError(Message):
    x: float = Field(description="E_x, m (field frame)")
    y: float = Field(description="E_y, m (field frame)")
    theta: float = Field(description="E_theta, rad")
    d: float = Field(description="E_d = E_x cos(theta) + E_y sin(theta), m")


class Command(Message):
    v: float = Field(description="body speed, m/s")
    omega: float = Field(description="body yaw rate, rad/s")
    omega_left: float = Field(description="left wheel angular velocity, rad/s")
    omega_right: float = Field(description="right wheel angular velocity, rad/s")


class Pose(Message):
    """`soccer/robot/{id}/pose`, published by vision."""

    robot_id: RobotId
    x: float = Field(description="m")
    y: float = Field(description="m")
    theta: float = Field(description="rad, (-pi, pi]")
    t_capture: Stamp = Field(description="when the camera exposed the frame, s")
    t_sent: Stamp = Field(description="when vision published this pose, s")
    camera: int = Field(ge=0, description="camera id")
    frame: int = Field(ge=0, description="frame sequence number of that camera")
    confidence: float = Field(ge=0.0, le=1.0, description="detection confidence, 0..1")


class Ball(Message):
    """`soccer/ball`, published by vision."""

    x: float
    y: float
    t_capture: Stamp
    t_sent: Stamp
    camera: int = Field(ge=0)
    frame: int = Field(ge=0)


class UnknownRobot(Message):
    """A robot seen without an id: its team's centre colour, spots that do not decode."""

    team: Literal["blue", "yellow"]
    x: float = Field(description="m")
    y: float = Field(description="m")
    theta: float | None = Field(default=None, description="rad, (-pi, pi]; null if unknown")
    confidence: float = Field(default=0.0, ge=0.0, le=1.0)


class UnidentifiedRobots(Message):
    """`soccer/vision/{camera}/unidentified`, published by vision once per frame in which
    it saw robots it could not identify (so control can avoid them, SSL-Vision style)."""

    camera: int = Field(ge=0)
    frame: int = Field(ge=0)
    t_capture: Stamp
    t_sent: Stamp
    robots: list[UnknownRobot] = Field(max_length=64)


class Goal(Message):
    """`soccer/robot/{id}/goal`, published and served by web."""

    robot_id: RobotId
    x: float = Field(description="m")
    y: float = Field(description="m")
    theta: float = Field(description="rad")
    max_speed: float | None = Field(default=None, gt=0.0, le=2.0, description="m/s")
    controller: ControllerName | None = Field(default=None, description="controller name")
    t_set: Stamp | None = Field(default=None, description="when the goal was set, s")


class Cmd(Message):
    """`soccer/robot/{id}/cmd`, published by control every period."""

    robot_id: RobotId
    seq: int = Field(ge=0, description="command sequence number, per robot")
    omega_left: float = Field(description="left wheel angular velocity, rad/s")
    omega_right: float = Field(description="right wheel angular velocity, rad/s")
    v: float = Field(description="m/s")
    omega: float = Field(description="rad/s")
    t_issue: Stamp = Field(description="when control issued the command, s")
    t_capture: Stamp | None = Field(description="t_capture of the pose it used, s")
    stop: bool = Field(default=False, description="a deliberate zero command")


class DetectedRobot(Message):
    """One robot of a `DetectionFrame` (its stamps are the frame's)."""

    robot_id: RobotId
    x: float = Field(description="m")
    y: float = Field(description="m")
    theta: float = Field(description="rad, (-pi, pi]")
    confidence: float = Field(ge=0.0, le=1.0, description="detection confidence, 0..1")


class DetectedBall(Message):
    x: float = Field(description="m")
    y: float = Field(description="m")


class DetectionFrame(Message):
    """`soccer/vision/{camera}/detections`: every robot and the ball one camera saw in one
    frame, with one stamp set (as SSL-Vision's detection frame). Published by vision before
    the per-robot `pose` and the `ball` it derives from it; control's hot path reads this."""

    camera: int = Field(ge=0, description="camera id")
    frame: int = Field(ge=0, description="frame sequence number of that camera")
    t_capture: Stamp = Field(description="when the camera exposed the frame, s")
    t_sent: Stamp = Field(description="when vision published this frame, s")
    robots: list[DetectedRobot] = Field(
        max_length=MAX_ROBOTS, description="at most one entry per robot id"
    )
    ball: DetectedBall | None = None

    def poses(self) -> list[Pose]:
        """The per-robot `Pose` messages this frame stands for."""
        return [
            Pose(robot_id=r.robot_id, x=r.x, y=r.y, theta=r.theta, t_capture=self.t_capture,
                 t_sent=self.t_sent, camera=self.camera, frame=self.frame,
                 confidence=r.confidence)
            for r in self.robots
        ]


class CmdBatch(Message):
    """`soccer/control/{instance}/cmds`: every command of one control tick, published at
    once; radio's hot path reads this. Each entry is the robot's `Cmd`, byte for byte what
    control publishes afterwards on `soccer/robot/{id}/cmd` for tools."""

    instance: str = Field(max_length=200, description="control instance name")
    t_issue: Stamp = Field(description="when control issued the commands, s")
    cmds: list[Cmd] = Field(max_length=MAX_ROBOTS, description="one per robot of the instance")


class IntentRobot(Message):
    """One robot of an `Intent`: where its reference (avoidance's carrot) is and goes."""

    robot_id: RobotId
    x: float = Field(description="carrot position at the intent's t, m")
    y: float = Field(description="m")
    vx: float = Field(ge=-10.0, le=10.0, description="carrot velocity, m/s (field frame)")
    vy: float = Field(ge=-10.0, le=10.0, description="m/s")
    active: bool = Field(description="the robot is driven and avoids (takes its half); "
                         "false: it stands (an obstacle that does not give way)")
    excess_m: float = Field(default=0.0, ge=0.0, le=10.0,
                            description="its disk is enlarged by this (its measured tracking "
                            "error beyond half the margin), m")
    path: list[list[float]] | None = Field(
        default=None, max_length=16,
        description="its nominal reference ahead: [x, y] at t + k * path_dt_s, k = 1..; m")


class Intent(Message):
    """`soccer/control/{instance}/intent`: every robot of one control instance, once a tick,
    so that another instance avoids these robots' planned motion instead of extrapolating
    their delayed poses (docs/control.md, "Avoidance")."""

    instance: str = Field(max_length=200, description="control instance name")
    t: Stamp = Field(description="the time the carrot positions are for (tick + period), s")
    path_dt_s: float = Field(default=0.0, ge=0.0, le=10.0, description="path point spacing, s")
    robots: list[IntentRobot] = Field(max_length=MAX_ROBOTS)


class Telemetry(Message):
    """`soccer/robot/{id}/telemetry`, published by control every period."""

    robot_id: RobotId
    t: Stamp
    state: RobotState
    controller: ControllerName
    measured: Pose2D | None = None
    predicted: Pose2D | None = None
    compensated: Pose2D | None = None
    reference: Pose2D | None = None
    goal: Pose2D | None = None
    error: PoseError | None = None
    delay: float | None = Field(default=None, description="now - t_capture of the pose used, s")
    tracking_error: float | None = Field(default=None, description="|reference(t) - measured|, m")
    command: Command
    instance: str | None = Field(default=None, description="control instance name")
    avoidance: Literal["off", "free", "avoiding", "blocked"] | None = Field(
        default=None, description="avoidance: off, free (on the nominal reference), avoiding "
        "(reference shaped round another robot), blocked (goal occupied)")
    min_gap: float | None = Field(
        default=None, ge=0.0, description="closest centre distance to another robot seen, m")
    path: list[list[float]] | None = Field(
        default=None, max_length=64,
        description="the reference ahead: [x, y] points, m (reference now, then onwards)")


class TruthRobot(Message):
    robot_id: RobotId
    x: float
    y: float
    theta: float
    v: float = Field(description="m/s")
    omega: float = Field(description="rad/s")
    contacts: int = Field(default=0, ge=0, description="robot-robot contacts begun so far")


class TruthBall(Message):
    x: float
    y: float


class Truth(Message):
    """`soccer/sim/truth`, simbot ground truth; for tests and evaluation only."""

    t: Stamp
    robots: list[TruthRobot]
    ball: TruthBall | None = None


class Estop(Message):
    """`soccer/estop`: emergency stop for all robots."""

    active: bool
    reason: str = Field(default="", max_length=500)
    t: Stamp | None = None


class Feedback(Message):
    """`soccer/robot/{id}/feedback`, published by radio from the robot's reports."""

    robot_id: RobotId
    t: Stamp = Field(description="when radio received the report, s")
    omega_left: float = Field(description="measured left wheel speed, rad/s")
    omega_right: float = Field(description="measured right wheel speed, rad/s")
    battery_v: float = Field(ge=0.0, description="battery voltage, V")
    last_seq: int = Field(ge=0, description="last command seq the robot applied")
    link_quality: float = Field(ge=0.0, le=1.0, description="acked / sent, recent window")
    flags: int = Field(default=0, ge=0, le=255)


class RadioRobotStats(Message):
    robot_id: RobotId
    sent: int = Field(ge=0)
    acked: int = Field(ge=0)
    lost: int = Field(ge=0)
    corrupt: int = Field(ge=0)


class RadioStats(Message):
    """`soccer/radio/stats`."""

    t: Stamp
    link: str
    packets_sent: int = Field(ge=0)
    packets_received: int = Field(ge=0)
    corrupt: int = Field(ge=0, description="received packets dropped as malformed")
    robots: list[RadioRobotStats]
    link_up: bool = Field(
        default=True,
        description="False from a failed send (or byte-stream read) until one succeeds again",
    )
    send_errors: int = Field(
        default=0, ge=0, description="link operations (sends, byte-stream reads) that failed"
    )
    link_errors: dict[str, int] = Field(
        default_factory=dict,
        description="failed link operations by cause (errno name, e.g. EINVAL; `resolve`)",
    )
    link_error: str | None = Field(
        default=None, max_length=300, description="the latest failure's message, if any"
    )


class FrameHeader(Message):
    """Header of a raw frame on `soccer/vision/{camera}/frame`.

    Wire form: the header as JSON in the Zenoh attachment, the pixels as the payload
    (row-major, `height*width*channels` bytes).
    """

    camera: int = Field(ge=0)
    frame: int = Field(ge=0)
    t_capture: Stamp
    width: int = Field(gt=0, le=16384)
    height: int = Field(gt=0, le=16384)
    pixel_format: Literal["bgr8", "gray8"] = "bgr8"

    @property
    def nbytes(self) -> int:
        return self.width * self.height * (3 if self.pixel_format == "bgr8" else 1)


MESSAGE_TYPES: dict[str, type[Message]] = {
    cls.__name__.lower(): cls
    for cls in (
        Pose,
        Ball,
        DetectionFrame,
        UnidentifiedRobots,
        Goal,
        Cmd,
        CmdBatch,
        Intent,
        Telemetry,
        Truth,
        Estop,
        Feedback,
        RadioStats,
        FrameHeader,
    )
}

M = TypeVar("M", bound=Message)


def encode(msg: Message) -> bytes:
    """JSON bytes of a message (the wire form of every non-frame topic)."""
    return msg.model_dump_json(exclude_none=False).encode()


def decode(cls: type[M], payload: bytes | bytearray | memoryview | str) -> M:
    """Parse and validate a payload; raises MessageError with the reason."""
    try:
        raw = payload if isinstance(payload, str) else bytes(payload)
        return cls.model_validate_json(raw)
    except ValidationError as exc:
        errs = "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or '<root>'}: {e['msg']}" for e in exc.errors()
        )
        raise MessageError(f"invalid {cls.__name__}: {errs}") from None


def json_schemas() -> dict[str, Any]:
    """JSON Schema of every message, for users of other languages."""
    return {name: cls.model_json_schema() for name, cls in MESSAGE_TYPES.items()}


def dumps_schemas() -> str:
    return json.dumps(json_schemas(), indent=2, sort_keys=True)
