"""Request and response bodies of the REST API (they generate the OpenAPI schema).

Goal validation lives here so the schema states it: a goal must keep the whole robot
inside the field (soccer.kernel.field.FIELD shrunk by ROBOT_RADIUS_M), numbers must be finite,
the controller must be one of soccer.kernel.messages.CONTROLLERS. Violations are 422s whose
`detail` names the field and the reason.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from soccer.kernel.field import FIELD, ROBOT_RADIUS_M
from soccer.kernel.messages import ControllerName, RobotState

X_MIN, X_MAX = FIELD.x_min + ROBOT_RADIUS_M, FIELD.x_max - ROBOT_RADIUS_M
Y_MIN, Y_MAX = FIELD.y_min + ROBOT_RADIUS_M, FIELD.y_max - ROBOT_RADIUS_M


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class GoalIn(_Strict):
    """A goal pose for one robot. theta is wrapped to (-pi, pi]."""

    x: float = Field(ge=X_MIN, le=X_MAX, description="m; inside the field minus the robot radius")
    y: float = Field(ge=Y_MIN, le=Y_MAX, description="m; inside the field minus the robot radius")
    theta: float = Field(default=0.0, ge=-1e6, le=1e6, description="rad, any finite angle")
    max_speed: float | None = Field(default=None, gt=0.0, le=2.0, description="m/s")
    controller: ControllerName | None = Field(default=None, description="controller name")


class PoseOut(BaseModel):
    x: float
    y: float
    theta: float


class GoalOut(PoseOut):
    robot_id: int
    max_speed: float | None = None
    controller: str | None = None
    t_set: float | None = None


class ErrorOut(BaseModel):
    x: float
    y: float
    theta: float
    d: float


class CommandOut(BaseModel):
    v: float
    omega: float
    omega_left: float
    omega_right: float


class RobotOut(BaseModel):
    robot_id: int
    seen: bool = Field(description="any telemetry or feedback received for this robot")
    state: RobotState | None
    controller: str | None
    pose: PoseOut | None = Field(description="latest measured pose (from control's telemetry)")
    reference: PoseOut | None
    goal: GoalOut | None
    error: ErrorOut | None
    tracking_error: float | None = Field(description="m")
    delay: float | None = Field(description="measurement delay, s")
    command: CommandOut | None
    telemetry_age: float | None = Field(description="now - telemetry.t, s")
    link_quality: float | None = Field(description="radio acked/sent, 0..1")
    battery_v: float | None


class RobotsOut(BaseModel):
    robots: list[RobotOut]


class HistoryOut(BaseModel):
    robot_id: int
    seconds: float
    columns: dict[str, list[float | str | None]] = Field(
        description="one list per column (t, x, y, theta, ref_*, e_*, delay, tracking_error, "
        "v, omega, state), oldest first; null where the value was absent"
    )


class EstopIn(_Strict):
    reason: str = Field(default="", max_length=500)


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
    status: Literal["ok"]
    services: list[ServiceOut]
    robot_claims: dict[str, str] = Field(
        default_factory=dict,
        description="robot id -> the control instance that claims it (liveliness)",
    )
    lag_s: dict[str, float | None]
    pose_delay_s: float | None
    estop: bool
    telemetry_received: int
    radio_link: RadioLinkOut | None = Field(
        default=None, description="radio link state from soccer/radio/stats (None: no stats yet)"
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
