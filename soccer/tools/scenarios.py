"""Offline experiments with many robots: the service's ControlLoop (with avoidance) driving
the simulated world (simbot's World: the robot model plus robot-robot contact) through
the delayed, noisy camera model. Time is simulated; nothing here reads a clock.

Scenarios (`SCENARIOS`): the paper's single robot; 6- and 22-robot mirror swaps (every
robot's goal is its start mirrored through the group's centre, so every path crosses all
the others); two crossing groups; a robot passing a stationary one; a goal occupied by a
stationary robot (ends `blocked`). Stationary robots are not driven by the loop: it sees
them only through their delayed poses (`soccer.control.others`), as it would see an
opponent or a robot of another control instance.

Per run: contacts (simbot's count), the closest true centre distance, the time until
every driven robot is at its goal (3 cm, 10 degrees) for good, and each robot's tracking
error |reference(t) - true position(t)| while nothing was in its way (the reference on
the nominal for the last second).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from soccer.control.avoid import AvoidParams
from soccer.control.loop import ControlLoop
from soccer.control.others import OtherRobots
from soccer.control.params import loop_params
from soccer.control.peers import PeerIntents, intent_of
from soccer.control.supervisor import HOLDING, STATE_NAMES
from soccer.kernel.robot import RobotParams
from soccer.simbot.contact import pair_distances
from soccer.simbot.sensor import SensorModel
from soccer.simbot.world import World, WorldParams

FloatArray = NDArray[np.float64]
CENTRE = (1.0, 1.0)


@dataclass(frozen=True)
class Setup:
    start: FloatArray  # (N, 3)
    goal: FloatArray  # (N, 3), NaN rows: stationary robot (not driven)


def mirror_swap(n: int, radius: float) -> Setup:
    """n robots on a circle round CENTRE facing in; each goal is the opposite point."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False) + 0.1
    cx, cy = CENTRE
    start = np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a), a + np.pi], -1)
    goal = np.stack([cx - radius * np.cos(a), cy - radius * np.sin(a), a + np.pi], -1)
    start[:, 2] = np.angle(np.exp(1j * start[:, 2]))
    goal[:, 2] = start[:, 2]
    return Setup(start, goal)


def crossing() -> Setup:
    """Three robots along +x and three along +y, crossing in the middle."""
    lanes = np.array([0.7, 1.0, 1.3])
    start = np.concatenate([np.stack([np.zeros(3), lanes, np.zeros(3)], -1),
                            np.stack([lanes, np.full(3, -0.2), np.full(3, np.pi / 2)], -1)])
    goal = np.concatenate([np.stack([np.full(3, 2.0), lanes, np.zeros(3)], -1),
                           np.stack([lanes, np.full(3, 1.9), np.full(3, np.pi / 2)], -1)])
    return Setup(start, goal)


def _one_and_still(goal_x: float) -> Setup:
    return Setup(np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]),
                 np.array([[goal_x, 1.0, 0.0], [np.nan, np.nan, np.nan]]))


SCENARIOS: dict[str, Callable[[], Setup]] = {
    "single": lambda: Setup(np.array([[0.0, 0.0, 0.0]]), np.array([[2.0, 2.0, np.pi / 2]])),
    "swap6": lambda: mirror_swap(6, 0.6),
    "swap22": lambda: mirror_swap(22, 1.05),
    "cross": crossing,
    "pass": lambda: _one_and_still(2.0),
    "occupied": lambda: _one_and_still(1.0),
}


@dataclass(frozen=True)
class RunConfig:
    delay_s: float = 0.15
    avoid: str = "orca"
    controller: str = "pfc-delay"
    seed: int = 0
    period_s: float = 1.0 / 60.0
    substeps: int = 4
    noise_xy_m: float = 0.002
    noise_theta_rad: float = 0.01
    slip: float = 0.03
    max_time_s: float = 40.0
    goal_tol_m: float = 0.03
    goal_tol_rad: float = math.radians(10.0)
    free_after_s: float = 1.0
    instances: int = 1
    """Control instances, the driven robots sharded among them (contiguous ids); each sees
    the others' robots through their delayed poses and (with `intent`) their intents,
    like two live processes."""
    intent: bool = True
    """Instances exchange their robots' intent (soccer/control/peers.py), a tick late (as
    over zenoh); False: each sees the others' robots only through their delayed poses."""


def _loop(ids: list[int], cfg: RunConfig) -> ControlLoop:
    """The service's loop, through the one parameter function (soccer/control/params.py)."""
    av = None if cfg.avoid == "off" else AvoidParams(method=cfg.avoid)
    return ControlLoop(ids, loop_params(
        RobotParams(slip=cfg.slip), period_s=cfg.period_s, expected_delay_s=cfg.delay_s,
        goal_tol_m=cfg.goal_tol_m, goal_tol_rad=cfg.goal_tol_rad, controller=cfg.controller,
        avoid=av))


class _Shard:
    """One control instance of a scenario: its loop and its view of every other robot."""

    def __init__(self, rows: NDArray[np.int64], goal: FloatArray, cfg: RunConfig, n: int):
        self.rows = rows
        self.loop = _loop([int(i) for i in rows], cfg)
        for i in rows:
            self.loop.set_goal(int(i), goal[i])
        self.others = OtherRobots(exclude={int(i) for i in rows})
        self.peers = PeerIntents(exclude={int(i) for i in rows}) if cfg.intent else None
        self.seen = np.setdiff1d(np.arange(n), rows)
        self.name = f"shard-{int(rows[0]) if rows.size else 0}"

    def tick(self, t: float, meas: FloatArray, tcap: FloatArray) -> Any:
        for i in self.seen:
            self.others.add(int(i), float(meas[i, 0]), float(meas[i, 1]), float(tcap[i]))
        ids, oxy, ovel = self.others.now(t)
        return self.loop.tick(t, meas[self.rows], tcap[self.rows], False, oxy, ovel,
                              self.others.span, ids,
                              None if self.peers is None else self.peers.now(t))

    def take(self, intents: list[Any]) -> None:
        """The other instances' intents of the last tick (what zenoh would have brought)."""
        if self.peers is not None:
            for m in intents:
                if m is not None and m.instance != self.name:
                    self.peers.add(m.t, m.robots)


def run_scenario(  # noqa: PLR0915
    name: str, cfg: RunConfig, clock: Callable[[], float] | None = None
) -> dict[str, Any]:
    """Simulate one scenario at one delay; the result row (SI units). With `clock` (a
    benchmark's timer) every `ControlLoop.tick` is timed and listed in `tick_s`."""
    setup = SCENARIOS[name]()
    n = setup.start.shape[0]
    driven = np.flatnonzero(np.isfinite(setup.goal[:, 0]))
    rng = np.random.default_rng(cfg.seed)
    world = World(np.arange(n), setup.start, None, WorldParams(robot=RobotParams(slip=cfg.slip)))
    sensor = SensorModel(1.0 / cfg.period_s, np.full(n, cfg.delay_s), cfg.noise_xy_m,
                         cfg.noise_theta_rad, np.random.default_rng(cfg.seed + 7919),
                         capacity=int((cfg.delay_s + 1.0) * cfg.substeps / cfg.period_s) + 64)
    shards = [_Shard(part, setup.goal, cfg, n)
              for part in np.array_split(driven, max(1, min(cfg.instances, driven.size)))]
    T, sub = cfg.period_s, cfg.substeps
    goal = setup.goal[driven]
    closest, t_all, last_bad = np.inf, None, 0.0
    last_active = np.full(n, -np.inf)
    free_err: list[list[float]] = [[] for _ in range(n)]
    blocked_seen = np.zeros(n, dtype=bool)
    ticks, t = int(cfg.max_time_s / T), 0.0
    cmd = np.zeros((n, 2))
    tick_s: list[float] = []
    state = np.zeros(n, dtype=np.int8)
    blocked_now = np.zeros(n, dtype=bool)
    ref_t = np.full((n, 2), np.nan)
    intents: list[Any] = []
    for k in range(ticks):
        t = k * T
        sensor.record(t, world.poses)
        meas, tcap, _ = sensor.read(t)
        sent = []
        for sh in shards:
            sh.take(intents)
            c0 = clock() if clock is not None else 0.0
            res = sh.tick(t, meas, tcap)
            if clock is not None:
                tick_s.append(clock() - c0)
            if len(shards) > 1 and cfg.intent:
                sent.append(intent_of(sh.loop, sh.name, t))
            rows = sh.rows
            cmd[rows, 0], cmd[rows, 1] = res.omega_left, res.omega_right
            state[rows] = res.decision.state
            if res.avoid is not None:
                last_active[rows[res.avoid.active]] = t
                blocked_seen[rows] |= res.avoid.blocked
                blocked_now[rows] = res.avoid.blocked
                ref_t[rows] = sh.loop.avoider.history_at(  # type: ignore[union-attr]
                    np.full(rows.size, t))
            else:
                ref_t[rows] = sh.loop.refs.sample(t)[0][:, :2]
        intents = sent
        err = np.hypot(*(ref_t - world.poses[:, :2]).T)
        free = (t - last_active > cfg.free_after_s) & np.isfinite(err)
        for j in driven[free[driven]]:
            free_err[j].append(float(err[j]))
        for j in range(sub):
            world.step(cmd, T / sub, rng)
            if j < sub - 1:
                sensor.record(t + (j + 1) * T / sub, world.poses)
            closest = min(closest, float(pair_distances(world.poses[:, :2]).min()) if n > 1
                          else np.inf)
        p = world.poses[driven]
        dist = np.hypot(*(p[:, :2] - goal[:, :2]).T)
        head = np.abs(np.angle(np.exp(1j * (p[:, 2] - goal[:, 2]))))
        at = (dist <= cfg.goal_tol_m) & (head <= cfg.goal_tol_rad)
        if not at.all():
            last_bad, t_all = t + T, None
        elif t_all is None:
            t_all = last_bad
        if t_all is not None and np.all(state[driven] == HOLDING) and t > t_all + 1.0:
            break
        if name == "occupied" and blocked_seen[driven].all() and t > 12.0:
            break
    states = [STATE_NAMES[int(state[j])] for j in driven]
    fe = [max(free_err[j]) if free_err[j] else None for j in driven]
    blocked_seen = blocked_seen[driven]
    return {
        "scenario": name, "robots": n, "driven": int(driven.size), "avoid": cfg.avoid,
        "instances": len(shards),
        "controller": cfg.controller, "delay_ms": round(cfg.delay_s * 1000), "seed": cfg.seed,
        "contacts": int(world.contacts.sum()), "closest_m": float(closest),
        "all_at_goal_s": t_all, "at_goal": int(at.sum()), "simulated_s": round(t + T, 3),
        "final_states": states, "blocked": int(blocked_seen.sum()),
        "free_max_error_m": max((e for e in fe if e is not None), default=None),
        "free_rms_error_m": float(np.sqrt(np.mean(np.concatenate(
            [np.square(free_err[j]) for j in driven if free_err[j]]))))
        if any(free_err[j] for j in driven) else None,
        "free_max_error_per_robot_m": fe,
        **({"tick_s": tick_s} if clock is not None else {}),
        "final_goal_error_m": [round(float(x), 4) for x in dist],
        "final_heading_error_rad": [round(float(x), 4) for x in head],
    }


def run_matrix(names: list[str], delays_s: list[float], methods: list[str],
               base: RunConfig | None = None) -> list[dict[str, Any]]:
    base = base or RunConfig()
    return [run_scenario(nm, replace(base, delay_s=d, avoid=m))
            for nm in names for m in methods for d in delays_s]


def format_rows(rows: list[dict[str, Any]]) -> str:
    head = (f"{'scenario':<9} {'avoid':<6} {'inst':>4} {'delay ms':>8} {'contacts':>8} "
            f"{'closest mm':>10} "
            f"{'at goal':>7} {'all at goal s':>13} {'free max cm':>11} {'free rms cm':>11} "
            f"{'blocked':>7}")
    out = [head, "-" * len(head)]
    for r in rows:
        fm, fr = r["free_max_error_m"], r["free_rms_error_m"]
        out.append(
            f"{r['scenario']:<9} {r['avoid']:<6} {r['instances']:>4} {r['delay_ms']:>8} "
            f"{r['contacts']:>8} "
            f"{r['closest_m'] * 1000 if math.isfinite(r['closest_m']) else float('nan'):>10.1f} "
            f"{r['at_goal']:>3}/{r['driven']:<3} "
            f"{'-' if r['all_at_goal_s'] is None else format(r['all_at_goal_s'], '.2f'):>13} "
            f"{'-' if fm is None else format(fm * 100, '.2f'):>11} "
            f"{'-' if fr is None else format(fr * 100, '.2f'):>11} {r['blocked']:>7}")
    return "\n".join(out)
