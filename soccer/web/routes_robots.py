"""REST: the field, the robots' latest facts and their telemetry history (read only)."""

import time
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query

from soccer.kernel.field import FIELD, ROBOT_RADIUS_M
from soccer.kernel.messages import CONTROLLERS, Pose2D
from soccer.web.deps import R404, Ctx
from soccer.web.models import FieldOut, HistoryOut, RobotOut, RobotsOut


def robots_router(ctx: Ctx) -> APIRouter:
    r = APIRouter(tags=["robots"])
    Known = Annotated[int, Depends(ctx.known)]

    def summary(rid: int) -> dict[str, Any]:
        g = ctx.backend.get_goal(rid)
        pose = None if g is None else Pose2D(x=g.x, y=g.y, theta=g.theta)
        extra = {} if g is None else {"robot_id": rid, "max_speed": g.max_speed,
                                      "controller": g.controller, "t_set": g.t_set,
                                      "armed": ctx.backend.goal_armed(rid)}  # fmt: skip
        return ctx.state.robot_summary(rid, pose, extra, time.time())

    @r.get("/api/field", response_model=FieldOut)
    def get_field() -> dict[str, Any]:
        """Field geometry (m), robot radius (m) and the controller names."""
        return {"x_min": FIELD.x_min, "x_max": FIELD.x_max, "y_min": FIELD.y_min,
                "y_max": FIELD.y_max, "robot_radius": ROBOT_RADIUS_M,
                "controllers": list(CONTROLLERS), "history_s": ctx.cfg.history_s}  # fmt: skip

    @r.get("/api/robots", response_model=RobotsOut)
    def list_robots() -> dict[str, Any]:
        """Every known robot: latest pose, state, goal, controller, errors, delay, link."""
        return {"robots": [summary(rid) for rid in ctx.state.known_ids()]}

    @r.get("/api/robots/{robot_id}", response_model=RobotOut, responses=R404)
    def get_robot(robot_id: Known) -> dict[str, Any]:
        """One robot's latest facts."""
        return summary(robot_id)

    @r.get("/api/robots/{robot_id}/telemetry", response_model=HistoryOut, responses=R404)
    def telemetry(
        robot_id: Known,
        seconds: Annotated[float, Query(gt=0.0, le=ctx.cfg.history_s, allow_inf_nan=False,
                                        description="how far back, s")] = 10.0,  # fmt: skip
    ) -> dict[str, Any]:
        """Recent telemetry of one robot from the bounded history buffer."""
        return {"robot_id": robot_id, "seconds": seconds,
                "columns": ctx.state.history(robot_id, seconds, time.time())}  # fmt: skip

    return r
