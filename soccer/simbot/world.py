"""Pure N-robot world: the core's robot model, field walls and a ball.

`World.step(wheel_cmd, dt, rng)` advances robots with `soccer.kernel.robot.plant_step`, keeps
each robot's centre at least ROBOT_RADIUS_M inside the walls of `soccer.kernel.field.FIELD`
(a robot driving into a wall slides along it), and moves the ball: rolling friction,
elastic-ish bounces off the walls, and pushes by robots that touch it. Robots are disks
that never pass through each other (`soccer.simbot.contact`: inelastic push/stop, counted
per robot in `World.contacts`). SI units; time is passed in; no clocks, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from soccer.kernel.field import FIELD, ROBOT_RADIUS_M, Field
from soccer.kernel.robot import PlantState, RobotParams, body_velocity, initial_state, plant_step
from soccer.simbot.contact import ContactParams, ContactState, resolve

BALL_RADIUS_M = 0.0215  # golf ball, as in small-size soccer


@dataclass(frozen=True)
class WorldParams:
    robot: RobotParams = RobotParams()
    field: Field = FIELD
    robot_radius: float = ROBOT_RADIUS_M
    ball_radius: float = BALL_RADIUS_M
    ball_friction: float = 0.4  # m/s^2 rolling deceleration
    ball_restitution: float = 0.6
    contact: bool = True
    """Robot-robot contact (disks of `robot_radius`); False: robots pass through."""


class World:
    def __init__(
        self,
        ids: ArrayLike,
        poses: ArrayLike,
        ball_xy: ArrayLike | None = None,
        params: WorldParams | None = None,
    ) -> None:
        self.params = params or WorldParams()
        self.ids = np.asarray(ids, dtype=int).reshape(-1)
        self.state: PlantState = initial_state(poses)
        if len(self.ids) != self.state.pose.shape[0]:
            raise ValueError(f"{len(self.ids)} ids but {self.state.pose.shape[0]} poses")
        self.state.pose[:, :2] = self.params.field.clamp(
            self.state.pose[:, :2], self.params.robot_radius
        )
        self.ball: NDArray[np.float64] | None = (
            None if ball_xy is None else np.asarray(ball_xy, float).reshape(2).copy()
        )
        self.ball_vel = np.zeros(2)
        self.t = 0.0
        self.contact = ContactState(len(self.ids))
        self._contact_params = ContactParams(radius_m=self.params.robot_radius)

    @property
    def contacts(self) -> NDArray[np.int64]:
        """Contacts begun so far, per robot (row order of `ids`)."""
        return self.contact.contacts

    @property
    def poses(self) -> NDArray[np.float64]:
        return self.state.pose

    @property
    def wheels(self) -> NDArray[np.float64]:
        return self.state.wheels

    def velocity(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(v m/s, omega rad/s) per robot from the actual wheel speeds."""
        return body_velocity(self.state, self.params.robot)

    def step(self, wheel_cmd: ArrayLike, dt: float, rng: np.random.Generator) -> None:
        """Advance the world by dt seconds under wheel commands (N, 2) rad/s."""
        p = self.params
        prev = self.state.pose[:, :2].copy()
        st = plant_step(self.state, wheel_cmd, dt, p.robot, rng)
        st.pose[:, :2] = p.field.clamp(st.pose[:, :2], p.robot_radius)
        if p.contact:
            st.pose[:, :2] = resolve(st.pose[:, :2], prev, self.contact, self._contact_params,
                                     lambda xy: p.field.clamp(xy, p.robot_radius))
        self.state = st
        if self.ball is not None:
            self._step_ball(prev, dt)
        self.t += dt

    def advance_to(
        self,
        t: float,
        setpoints: Callable[[float], ArrayLike],
        max_dt: float,
        rng: np.random.Generator,
        on_step: Callable[[float], None] | None = None,
    ) -> int:
        """Integrate from `self.t` up to time `t` (s, the caller's clock) in equal steps of
        at most `max_dt`, each under `setpoints(step start)` (N, 2) rad/s; `on_step(dt)`
        after each. Returns the number of steps (0 when less than 0.1 ms is left).

        Calling it at a command's arrival before applying the command makes the input
        piecewise constant with its switch exactly there, whatever the step rate."""
        span = t - self.t
        if span < 1e-4:
            return 0
        n = max(1, math.ceil(span / max_dt - 1e-9))
        dt = span / n
        t0 = self.t
        for j in range(n):
            self.step(setpoints(t0 + j * dt), dt, rng)
            if on_step is not None:
                on_step(dt)
        self.t = t
        return n

    def _step_ball(self, prev_xy: NDArray[np.float64], dt: float) -> None:
        p = self.params
        assert self.ball is not None
        b, vel = self.ball, self.ball_vel
        speed = float(np.hypot(*vel))
        if speed > 0:
            vel *= max(0.0, speed - p.ball_friction * dt) / speed
        b += vel * dt
        # robots push the ball: move it out of any robot it overlaps, taking the robot's speed
        robots = self.state.pose[:, :2]
        d = b[None, :] - robots
        dist = np.hypot(d[:, 0], d[:, 1])
        reach = p.robot_radius + p.ball_radius
        for k in np.flatnonzero(dist < reach):
            n = d[k] / dist[k] if dist[k] > 1e-9 else np.array([1.0, 0.0])
            b[:] = robots[k] + n * reach
            rv = (robots[k] - prev_xy[k]) / dt if dt > 0 else np.zeros(2)
            along = float(rv @ n)
            if along > float(vel @ n):
                vel += (along * (1 + p.ball_restitution) - float(vel @ n)) * n
        f, r = p.field, p.ball_radius
        for axis, lo, hi in ((0, f.x_min + r, f.x_max - r), (1, f.y_min + r, f.y_max - r)):
            if b[axis] < lo:
                b[axis] = lo
                vel[axis] = abs(vel[axis]) * p.ball_restitution
            elif b[axis] > hi:
                b[axis] = hi
                vel[axis] = -abs(vel[axis]) * p.ball_restitution
