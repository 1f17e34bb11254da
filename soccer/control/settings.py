"""`soccer-host control` settings: one pydantic-settings class (env `SOCCER_...`, TOML table
`[control]`); the CLI options are derived from it (soccer/tools/cli/options.py), and its
`loop_params` goes through the one function the experiment and the benches use
(soccer/control/params.py)."""

from __future__ import annotations

import math
import os
import socket
from typing import Literal

from pydantic import model_validator

from soccer.control.avoid import AvoidParams
from soccer.control.loop import LoopParams
from soccer.control.params import loop_params
from soccer.fabric import bus
from soccer.fabric.config import ServiceSettings
from soccer.kernel.robot import RobotParams


class ControlSettings(ServiceSettings):
    """`soccer-host control` settings (env `SOCCER_...`, TOML table `[control]`)."""

    robots: str = "0-10"
    """Robot ids: '0-10', '0,3,5-7'."""
    period_ms: float = 1000.0 / 60.0
    """Control period, ms."""
    stale_ms: float = 250.0
    """A pose is stale after the expected delay + this, ms."""
    delay_ms: float = 150.0
    """Expected sensor delay, ms; a pose older than delay_ms + stale_ms is stale."""
    controller: str = "pfc-delay"
    """Default controller (pid, fuzzy, pfc, pfc-delay, kanayama)."""
    actuation_delay_ms: float = 0.0
    """Command issue -> the robot's wheels get it (radio hop, firmware step); the
    delay-aware predictors model it. Measure it on your link (docs/control.md)."""
    goal_tol_m: float = 0.02
    """A robot within this distance of its goal (and heading tolerance) holds, m."""
    goal_tol_deg: float = 10.0
    """Heading tolerance at the goal, degrees."""
    align: bool = True
    """Phase-align ticks to pose arrivals (period unchanged)."""
    trigger: Literal["grid", "frame"] = "frame"
    """`frame` (default): tick as soon as every robot seen in the last 0.25 s has a pose of
    the newest frame (same `t_capture`; one camera), at most one tick per grid slot and at
    least half a period apart; the (aligned) grid time is the deadline, so without complete
    frames (several cameras, lost poses) it runs as `grid`. `grid`: ticks on the (aligned)
    grid only."""
    align_margin_ms: float = 0.5
    """Phase alignment: the target wait of a frame's last pose before the tick, ms."""
    goal_fetch_s: float = 1.0
    """At start, wait this long for the current goals and e-stop state, s."""
    claim_check_s: float = 0.5
    """At start, look this long for live claims on our robots, s."""
    telemetry: bool = True
    """Publish soccer/robot/{id}/telemetry every tick."""
    avoid: Literal["orca", "sample", "none", "off"] = "orca"
    """Avoidance of the other robots (docs/control.md, "Avoidance"): `orca` (default),
    `sample`, `none` (carrots without avoidance), `off` (no carrot: the nominal reference)."""
    avoid_margin_mm: float = 50.0
    """Added to two robot radii between robots of this instance (their tracking error)."""
    avoid_other_margin_mm: float = 50.0
    """The same against robots seen only through their (extrapolated) poses."""
    cmd_hold_ms: float = 200.0
    """How long the robot end keeps driving on a command with no newer one: radio's
    `stale_ms` (it resends the command that long, then STOP). After a longer gap between
    ticks (a stalled host) the predictor has the robots stop there, ms (0: never)."""
    derived_delay_ms: float = 2.0
    """The per-robot `cmd` and `telemetry` of a tick go out this long after its `CmdBatch`
    (a worker thread; docs/topics.md, "The hot path"): their encoding and 2 x N puts then
    do not compete for the CPUs with the batch's way to the radio, ms (0 - 50)."""
    goals_per_tick: int = 8
    """At most this many new goals are taken per tick, the rest (in order of arrival) on
    the next ticks: each is a replan (about 1 ms, up to 5 ms for a slow 50 s path), and a
    tick longer than `cmd_hold_ms` reads as a stalled host, which replans everyone again
    (docs/control.md, "A stalled host"). Cleared goals are not counted."""
    cmd_express: bool = False
    """Send each cmd at once instead of letting zenoh batch them (see docs/topics.md)."""
    instance: str = ""
    """Instance name; empty -> `<host>-<pid>`."""

    @model_validator(mode="after")
    def _check(self) -> ControlSettings:
        if self.goals_per_tick < 1:
            raise ValueError(f"goals_per_tick must be at least 1, got {self.goals_per_tick}")
        if not 0.0 <= self.derived_delay_ms <= 50.0:
            raise ValueError(f"derived_delay_ms must be in [0, 50], got {self.derived_delay_ms}")
        self.robot_ids()
        self.loop_params()
        return self

    def robot_ids(self) -> list[int]:
        return bus.parse_ids(self.robots)

    def loop_params(self) -> LoopParams:
        """The loop's parameters from these settings and the robot model, through the one
        function the experiment and the benches use too (soccer/control/params.py)."""
        if not 0.0 <= self.actuation_delay_ms < self.period_ms:
            raise ValueError(
                f"actuation_delay_ms must be in [0, period_ms), got {self.actuation_delay_ms}"
            )
        return loop_params(
            RobotParams(),
            period_s=self.period_ms / 1000.0,
            expected_delay_s=self.delay_ms / 1000.0,
            stale_age_s=self.stale_ms / 1000.0,
            goal_tol_m=self.goal_tol_m,
            goal_tol_rad=math.radians(self.goal_tol_deg),
            controller=self.controller,
            actuation_delay_s=self.actuation_delay_ms / 1000.0,
            cmd_hold_s=self.cmd_hold_ms / 1000.0,
            avoid=None if self.avoid == "off" else AvoidParams(
                method=self.avoid, margin_m=self.avoid_margin_mm / 1000.0,
                other_margin_m=self.avoid_other_margin_mm / 1000.0,
            ),
        )

    def instance_name(self) -> str:
        return self.instance or f"{socket.gethostname()}-{os.getpid()}"
