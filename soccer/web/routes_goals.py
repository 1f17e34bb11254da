"""REST: set, read, arm and clear goals (stored, published on Zenoh by the backend)."""

import time
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException
from fastapi.responses import Response

from soccer.kernel.kinematics import wrap_angle
from soccer.kernel.messages import Goal
from soccer.web.deps import R400, R401, R404, Ctx, Responses
from soccer.web.models import ArmedOut, GoalIn, GoalOut, Problem

NO_GOAL: Responses = {404: {"model": Problem, "description": "unknown robot or no goal"}}


def goals_router(ctx: Ctx) -> APIRouter:
    r = APIRouter(tags=["goals"])
    Known = Annotated[int, Depends(ctx.known)]
    backend, auth = ctx.backend, ctx.auth

    def goal_out(g: Goal) -> dict[str, Any]:
        return {**g.model_dump(), "armed": backend.goal_armed(g.robot_id)}

    @r.put("/api/robots/{robot_id}/goal", response_model=GoalOut, dependencies=auth,
           responses={**R404, **R401, **R400})
    def put_goal(robot_id: Known, body: GoalIn) -> dict[str, Any]:
        """Set the goal pose; stored (survives restarts) and published on Zenoh."""
        t0 = time.perf_counter()
        goal = Goal(robot_id=robot_id, x=body.x, y=body.y, theta=float(wrap_angle(body.theta)),
                    max_speed=body.max_speed, controller=body.controller,
                    t_set=time.time())  # fmt: skip
        backend.set_goal(goal)
        ctx.metrics.goal_latency.observe(time.perf_counter() - t0)
        return goal_out(goal)

    @r.get("/api/robots/{robot_id}/goal", response_model=GoalOut, responses=NO_GOAL)
    def get_goal(robot_id: Known) -> dict[str, Any]:
        """The robot's current goal (`armed`: false while a restored goal waits to be armed)."""
        g = backend.get_goal(robot_id)
        if g is None:
            raise HTTPException(404, f"robot {robot_id} has no goal")
        return goal_out(g)

    @r.post("/api/robots/{robot_id}/goal/arm", response_model=GoalOut, dependencies=auth,
            responses={**R401, **NO_GOAL})
    def arm_goal(robot_id: Known) -> dict[str, Any]:
        """Drive a goal restored after a restart: publish it and serve it to control."""
        g = backend.arm_goal(robot_id)
        if g is None:
            raise HTTPException(404, f"robot {robot_id} has no goal")
        return goal_out(g)

    @r.post("/api/goals/arm", response_model=ArmedOut, dependencies=auth, responses=R401)
    def arm_all() -> dict[str, Any]:
        """Arm every restored goal at once."""
        armed = [backend.arm_goal(rid) for rid in backend.disarmed_ids()]
        return {"armed": [goal_out(g) for g in armed if g is not None]}

    @r.delete("/api/robots/{robot_id}/goal", status_code=204, dependencies=auth,
              responses={**R404, **R401})
    def delete_goal(robot_id: Known) -> Response:
        """Clear the goal (published as a Zenoh DELETE on the goal key)."""
        backend.clear_goal(robot_id)
        return Response(status_code=204)

    return r
