"""What the web app's routers share: its port, its settings, its context, auth and ids.

`create_app` (soccer/web/app.py) builds one `Ctx` and hands it to each router factory
(soccer/web/routes_*.py); the app never touches Zenoh itself: it talks to a `Backend` (the
service module's Zenoh adapter, soccer/web/service.py, or anything with the same methods).
"""

from dataclasses import dataclass, field
from typing import Annotated, Any, Protocol

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from soccer.kernel.messages import Estop, Goal
from soccer.web.errors import bad_robot_id
from soccer.web.guard import GuardConfig
from soccer.web.models import Problem
from soccer.web.state import WebState
from soccer.web.stream import Broadcaster, Metrics

Responses = dict[int | str, dict[str, Any]]
R404: Responses = {404: {"model": Problem, "description": "unknown robot"}}
R401: Responses = {401: {"model": Problem, "description": "missing or wrong bearer token"}}
R400: Responses = {400: {"model": Problem, "description": "the body is not JSON"},
                   403: {"model": Problem, "description": "cross-origin request"},
                   413: {"model": Problem, "description": "body too large"},
                   415: {"model": Problem, "description": "body not application/json"}}
BEARER = HTTPBearer(auto_error=False, description="SOCCER_API_TOKEN, when set")


class Backend(Protocol):
    state: WebState

    def set_goal(self, goal: Goal) -> None: ...
    def clear_goal(self, robot_id: int) -> bool: ...
    def get_goal(self, robot_id: int) -> Goal | None: ...
    def set_estop(self, active: bool, reason: str) -> Estop: ...
    def goal_armed(self, robot_id: int) -> bool: ...
    def arm_goal(self, robot_id: int) -> Goal | None: ...
    def disarmed_ids(self) -> list[int]: ...
    def connected(self) -> bool: ...


@dataclass
class AppConfig:
    api_token: str | None = None
    history_s: float = 30.0
    ws_rate_hz: float = 30.0
    cors_origins: list[str] = field(default_factory=list)
    allowed_hosts: list[str] = field(default_factory=list)  # besides loopback; "*": any
    max_body_bytes: int = 16 * 1024
    required_services: list[str] = field(default_factory=list)  # 503 while one is missing


@dataclass
class Ctx:
    """One app's backend, settings, metrics, telemetry broadcaster and guard."""

    backend: Backend
    cfg: AppConfig
    metrics: Metrics
    bc: Broadcaster
    guard: GuardConfig

    @property
    def state(self) -> WebState:
        return self.backend.state

    def require_token(
        self, cred: Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER)],
    ) -> None:
        """Declares the bearer scheme in the schema; the Guard checks it before the body."""
        if not self.guard.token_ok(f"Bearer {cred.credentials}" if cred is not None else None):
            raise HTTPException(401, "missing or wrong bearer token",
                                headers={"WWW-Authenticate": "Bearer"})  # fmt: skip

    def known(self, request: Request, robot_id: int) -> int:
        """The path's robot id, in its one spelling, of a robot this server knows."""
        raw = request.path_params.get("robot_id")
        if raw != str(robot_id):  # "01", "1.0", "+1": one id, one spelling
            raise bad_robot_id(str(raw))
        if not self.state.known(robot_id):
            raise HTTPException(404, f"unknown robot {robot_id}")
        return robot_id

    @property
    def auth(self) -> list[Any]:
        """The dependencies of a mutating endpoint."""
        return [Depends(self.require_token)]
