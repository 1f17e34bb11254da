"""Request and response bodies of the REST API (they generate the OpenAPI schema).

Shapes that exist on the wire are the message schemas themselves
(`soccer.kernel.messages`: Pose2D, PoseError, Command, Goal, Estop, RobotId, ...); this
module only adds what REST has on top (a goal's `armed` flag, the robot summary, health).

Goal validation lives here so the schema states it: a goal must keep the whole robot
inside the field (soccer.kernel.field.FIELD shrunk by ROBOT_RADIUS_M), numbers must be finite,
|theta| <= 1e6 rad, the controller must be one of soccer.kernel.messages.CONTROLLERS.
Violations are 422s whose `detail` names the field and the reason. The same check is
applied to goals read back from the store (`check_stored_goal`).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError

from soccer.kernel.field import FIELD, ROBOT_RADIUS_M
from soccer.kernel.messages import (
    Command,
    ControllerName,
    Estop,
    Goal,
    Pose2D,
    PoseError,
    RobotId,
    RobotState,
)

X_MIN, X_MAX = FIELD.x_min + ROBOT_RADIUS_M, FIELD.x_max - ROBOT_RADIUS_M
Y_MIN, Y_MAX = FIELD.y_min + ROBOT_RADIUS_M, FIELD.y_max - ROBOT_RADIUS_M
THETA_LIMIT = 1e6  # rad; beyond it a float's remainder loses meaning for a heading


def _encodable(s: str) -> str:
    """Reject lone UTF-16 surrogates ("\\ud800"): JSON allows them, UTF-8 cannot carry them."""
    try:
        s.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError("text must be valid Unicode (no lone surrogates)") from None
    return s


Text = Annotated[str, AfterValidator(_encodable)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class GoalIn(_Strict):
    """A goal pose for one robot (messages.Goal without robot_id/t_set, bounded).

    theta is optional (default 0 rad) and wrapped to (-pi, pi]."""

    x: float = Field(ge=X_MIN, le=X_MAX, description="m; inside the field minus the robot radius")
    y: float = Field(ge=Y_MIN, le=Y_MAX, description="m; inside the field minus the robot radius")
    theta: float = Field(
        default=0.0, ge=-THETA_LIMIT, le=THETA_LIMIT,
        description="rad, |theta| <= 1e6, wrapped to (-pi, pi]; default 0",
    )  # fmt: skip
    max_speed: float | None = Field(default=None, gt=0.0, le=2.0, description="m/s")
    controller: ControllerName | None = Field(default=None, description="controller name")


def check_stored_goal(goal: Goal) -> str | None:
    """Why a goal read back from the store would not be accepted over REST (None if fine)."""
    try:
        GoalIn(x=goal.x, y=goal.y, theta=goal.theta, max_speed=goal.max_speed,
               controller=goal.controller)  # fmt: skip
    except ValidationError as exc:
        return "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
    return None


class GoalOut(Goal):
    """messages.Goal as stored, plus whether it is driven."""

    armed: bool = Field(
        default=True,
        description="true: published and served to control; false: restored after a restart "
        "and held back until an operator arms it (POST .../goal/arm) or sets a new goal",
    )


class RobotOut(BaseModel):
    robot_id: RobotId
    seen: bool = Field(description="any telemetry or feedback received for this robot")
    state: RobotState | None
    controller: ControllerName | None
    pose: Pose2D | None = Field(description="latest measured pose (from control's telemetry)")
    reference: Pose2D | None
    goal: GoalOut | None
    error: PoseError | None
    tracking_error: float | None = Field(description="m")
    delay: float | None = Field(description="measurement delay, s")
    command: Command | None
    telemetry_age: float | None = Field(description="now - telemetry.t, s")
    link_quality: float | None = Field(description="radio acked/sent, 0..1")
    battery_v: float | None


class RobotsOut(BaseModel):
    robots: list[RobotOut]


class ArmedOut(BaseModel):
    armed: list[GoalOut] = Field(description="the goals armed by this request")


class HistoryOut(BaseModel):
    robot_id: RobotId
    seconds: float
    columns: dict[str, list[float | str | None]] = Field(
        description="one list per column (t, x, y, theta, ref_*, e_*, delay, tracking_error, "
        "v, omega, state), oldest first; null where the value was absent"
    )


class EstopIn(_Strict):
    reason: Text = Field(default="", max_length=Estop.model_fields["reason"].metadata[0].max_length)


class EstopOut(BaseModel):
    active: bool
    reason: str
    t: float | None


class ServiceOut(BaseModel):
    key: str
    service: str
    instance: str
    alive: bool
    since: float
    lag_s: float | None


class RadioLinkOut(BaseModel):
    """The radio link's state from the latest `soccer/radio/stats`."""

    up: bool
    link: str
    send_errors: int
    error: str | None
    t: float


class HealthOut(BaseModel):
    status: Literal["ok", "degraded"] = Field(
        description="ok (HTTP 200) or degraded (HTTP 503): see `missing`"
    )
    missing: list[str] = Field(
        default_factory=list,
        description="what is needed and not there: 'zenoh router', a required service "
        "(SOCCER_REQUIRED_SERVICES) without a liveliness token, 'radio link'",
    )
    services: list[ServiceOut]
    robot_claims: dict[str, str] = Field(
        default_factory=dict,
        description="robot id -> the control instance that claims it (liveliness)",
    )
    lag_s: dict[str, float | None]
    pose_delay_s: float | None
    estop: bool
    telemetry_received: int
    goals_disarmed: list[int] = Field(
        default_factory=list, description="robots whose restored goal waits to be armed"
    )
    radio_link: RadioLinkOut | None = Field(
        default=None, description="radio link state from soccer/radio/stats (None: no stats "
        "yet); a link that is down is listed in `missing` (503)"
    )


class FieldOut(BaseModel):
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    robot_radius: float
    controllers: list[str]
    history_s: float


class Problem(BaseModel):
    detail: str
