"""Per-robot supervisor: the safety state machine around the controllers (pure, vectorised).

States (names are the telemetry `state` values):

- ``idle``: no goal; zero command.
- ``tracking``: goal set, pose fresh; the controller runs along the reference.
- ``holding``: the reference has ended and the measured pose is within the goal
  tolerance; zero command. If the robot is pushed away (error beyond
  ``release_factor`` x tolerance) it goes back to ``tracking`` on a fresh reference.
- ``stale``: goal set but no pose newer than ``expected_delay_s + stale_age_s``
  (measured from ``t_capture``, i.e. from when the frame was exposed); zero command.
  When poses return it resumes ``tracking`` on a fresh reference from the measured pose.
- ``estop``: emergency stop active; zero command for every robot until released,
  then ``tracking`` on a fresh reference (or ``idle`` without a goal).
- ``blocked``: tracking, but another robot stands on (or next to) the goal; avoidance
  holds the reference at the margin (set by `soccer.control.loop` from
  `soccer.control.avoid`; for the state machine it is ``tracking``).

Everything here is numpy in, numpy out; time is passed in (wall-clock seconds, the
same clock as ``t_capture``). No I/O, no clocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from soccer.control import kernels
from soccer.kernel.kinematics import wrap_angle

IDLE, TRACKING, HOLDING, STALE, ESTOP, BLOCKED = 0, 1, 2, 3, 4, 5
STATE_NAMES: tuple[str, ...] = ("idle", "tracking", "holding", "stale", "estop", "blocked")

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]
StateArray = NDArray[np.int8]


@dataclass(frozen=True)
class SupervisorParams:
    """Thresholds of the state machine (SI units)."""

    expected_delay_s: float = 0.15
    """Expected sensor delay (capture -> pose available), s."""
    stale_age_s: float = 0.25
    """How much older than the expected delay a pose may be before it is stale, s."""
    goal_tol_m: float = 0.03
    """Position tolerance for `holding`, m."""
    goal_tol_rad: float = math.radians(10.0)
    """Heading tolerance for `holding`, rad."""
    release_factor: float = 3.0
    """`holding` -> `tracking` when an error exceeds this multiple of its tolerance."""
    reapproach_m: float = 0.02
    """A tracking robot whose reference has ended, seen by the camera after that end (so at
    rest), and still farther than max(goal_tol_m, reapproach_m) from the goal gets a fresh
    reference from that pose, turn - drive - turn (a unicycle cannot close a sideways error
    by standing on the last reference point; at long delays the slip drift of the last
    seconds leaves one), m."""

    def __post_init__(self) -> None:
        for name in ("expected_delay_s", "stale_age_s", "goal_tol_m", "goal_tol_rad",
                     "reapproach_m"):
            if not (getattr(self, name) >= 0.0 and math.isfinite(getattr(self, name))):
                raise ValueError(f"{name} must be finite and >= 0, got {getattr(self, name)}")
        if not self.release_factor >= 1.0:
            raise ValueError(f"release_factor must be >= 1, got {self.release_factor}")

    @property
    def max_pose_age_s(self) -> float:
        """A pose older than this (now - t_capture) is stale, s."""
        return self.expected_delay_s + self.stale_age_s


@dataclass(frozen=True)
class Decision:
    """What the caller must do this tick, per robot (all arrays shape (N,))."""

    state: StateArray
    run: BoolArray
    """Step the controller and send its command."""
    zero: BoolArray
    """Send a zero (stop) command instead."""
    replan: BoolArray
    """Build a fresh reference from the measured pose before stepping (implies reset)."""
    reset: BoolArray
    """Make the controller forget this robot's history."""
    reapproach: BoolArray
    """The replan is a re-approach from rest (see SupervisorParams.reapproach_m)."""


def pose_fresh(t: float, t_capture: FloatArray, max_age_s: float) -> BoolArray:
    """True where a pose exists (finite t_capture) and is at most `max_age_s` old at `t`."""
    tc = np.asarray(t_capture, dtype=float)
    return np.isfinite(tc) & (t - tc <= max_age_s)  # NaN compares False


def goal_errors(pose: FloatArray, goal: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(distance to goal m, |heading error| rad) per robot; NaN rows give NaN (compiled:
    `kernels.goal_errors_kernel`, the same as `goal_errors_numpy`)."""
    return kernels.goal_errors_kernel(np.ascontiguousarray(pose, dtype=float).reshape(-1, 3),
                                      np.ascontiguousarray(goal, dtype=float).reshape(-1, 3))


def goal_errors_numpy(pose: FloatArray, goal: FloatArray) -> tuple[FloatArray, FloatArray]:
    """`goal_errors` in numpy (the reference)."""
    p = np.asarray(pose, dtype=float).reshape(-1, 3)
    g = np.asarray(goal, dtype=float).reshape(-1, 3)
    dist = np.hypot(g[:, 0] - p[:, 0], g[:, 1] - p[:, 1])
    d = g[:, 2] - p[:, 2]
    dth = np.abs(wrap_angle(d))
    return dist, dth


def _b(a: BoolArray, n: int) -> BoolArray:
    return np.ascontiguousarray(a, dtype=bool).reshape(n)


def _f(a: FloatArray, n: int) -> FloatArray:
    return np.ascontiguousarray(a, dtype=float).reshape(n)


class Supervisor:
    """The state machine for N robots (slots 0..N-1), advanced once per control tick."""

    def __init__(self, n_robots: int, params: SupervisorParams | None = None) -> None:
        self.params = params or SupervisorParams()
        self.state: StateArray = np.full(n_robots, IDLE, dtype=np.int8)
        self._seen_done = np.zeros(n_robots, dtype=bool)  # previous tick's ref_seen_done

    @property
    def n(self) -> int:
        return int(self.state.shape[0])

    def step(
        self,
        t: float,
        t_capture: FloatArray,
        has_goal: BoolArray,
        new_goal: BoolArray,
        ref_done: BoolArray,
        goal_dist_m: FloatArray,
        goal_heading_rad: FloatArray,
        estop: bool,
        ref_seen_done: BoolArray | None = None,
    ) -> Decision:
        """Advance every robot one tick.

        t: wall time of this tick, s. t_capture: capture stamp of each robot's latest pose
        (NaN if none yet). has_goal / new_goal: a goal is set / was set or replaced since
        the previous tick. ref_done: the robot's reference has reached its end time.
        goal_dist_m / goal_heading_rad: measured pose vs goal (NaN without a pose).
        ref_seen_done: the reference had ended at the pose's t_capture (default: no
        re-approach; SupervisorParams.reapproach_m). Compiled (`kernels.supervise`), the
        same as `step_numpy`.
        """
        p = self.params
        n = self.n
        seen = self._seen_done if ref_seen_done is None else _b(ref_seen_done, n)
        state, replan, reset, reapproach = kernels.supervise(
            float(t), _f(t_capture, n), _b(has_goal, n), _b(new_goal, n), _b(ref_done, n),
            _f(goal_dist_m, n), _f(goal_heading_rad, n), bool(estop), seen,
            ref_seen_done is not None, self.state, self._seen_done, p.max_pose_age_s,
            p.goal_tol_m, p.goal_tol_rad, p.release_factor, p.reapproach_m)
        self.state = state
        run = state == TRACKING
        return Decision(state=state.copy(), run=run, zero=~run, replan=replan, reset=reset,
                        reapproach=reapproach)

    def step_numpy(
        self,
        t: float,
        t_capture: FloatArray,
        has_goal: BoolArray,
        new_goal: BoolArray,
        ref_done: BoolArray,
        goal_dist_m: FloatArray,
        goal_heading_rad: FloatArray,
        estop: bool,
        ref_seen_done: BoolArray | None = None,
    ) -> Decision:
        """`step` in numpy (the reference the kernel is tested against)."""
        p = self.params
        n = self.n
        prev = self.state
        has_goal = np.asarray(has_goal, dtype=bool)
        new_goal = np.asarray(new_goal, dtype=bool) & has_goal
        fresh = pose_fresh(t, t_capture, p.max_pose_age_s)
        state = np.full(n, IDLE, dtype=np.int8)
        replan = np.zeros(n, dtype=bool)
        reapproach = np.zeros(n, dtype=bool)
        if estop:
            state[:] = ESTOP
        else:
            state[has_goal & ~fresh] = STALE
            live = has_goal & fresh
            dist = np.asarray(goal_dist_m, dtype=float)
            head = np.asarray(goal_heading_rad, dtype=float)
            within = (dist <= p.goal_tol_m) & (head <= p.goal_tol_rad)  # NaN -> False
            pushed = (dist > p.release_factor * p.goal_tol_m) | (
                head > p.release_factor * p.goal_tol_rad
            )
            ref_done = np.asarray(ref_done, dtype=bool)
            # (re)start tracking on a fresh reference: new goal, or back from a zero state
            restart = live & (new_goal | (prev == IDLE) | (prev == STALE) | (prev == ESTOP))
            # already there (a control restart re-fetching the goal it had reached, an
            # e-stop released at the goal): hold, do not plan a turn-drive-turn over a few
            # millimetres towards a noise-defined bearing
            at_goal = restart & within
            restart &= ~within
            was_tracking = live & ~restart & (prev == TRACKING)
            was_holding = live & ~restart & (prev == HOLDING)
            released = was_holding & pushed
            replan = restart | released
            if ref_seen_done is not None:
                # once per reference: on the first frame exposed after it ended
                seen = np.asarray(ref_seen_done, dtype=bool)
                first = seen & ~self._seen_done
                self._seen_done = seen
                off = dist > max(p.goal_tol_m, p.reapproach_m)  # NaN -> False
                reapproach = was_tracking & ref_done & first & off
                replan |= reapproach
            state[replan] = TRACKING
            state[was_tracking] = np.where(ref_done[was_tracking] & within[was_tracking],
                                           HOLDING, TRACKING)
            state[was_holding & ~pushed] = HOLDING
            state[at_goal] = HOLDING
        self.state = state
        run = state == TRACKING
        reset = replan | (state != prev)
        return Decision(state=state.copy(), run=run, zero=~run, replan=replan, reset=reset,
                        reapproach=reapproach)
