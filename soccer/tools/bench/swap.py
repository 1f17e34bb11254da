"""`soccer-host bench swap`: issue 12's must-show 2, live. `up --robots N` (simbot,
virtual camera, vision, control, radio over UDP, web), the robots on a circle facing in,
every goal the mirror image of the start through the centre put over REST; the truth
(`soccer/sim/truth`) is watched for the closest centre distance, the contacts simbot
counts and the time until every robot is at its goal. `split=True` drives the robots
from two control instances (ids sharded: up's control takes the first half, a second
`soccer-host control` the rest), which see each other only through zenoh poses.
Reads clocks and starts processes: not pure.
"""

from __future__ import annotations

import io
import math
import socket
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

POS_TOL_M, HEAD_TOL_RAD = 0.05, math.radians(10.0)


def mirror_poses(n: int, radius: float = 0.6, centre: tuple[float, float] = (1.0, 1.0)
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(start, goal) (n, 3): on a circle facing the centre; goal = start mirrored."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False) + 0.1
    head = np.angle(np.exp(1j * (a + np.pi)))
    start = np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), head], -1)
    goal = np.stack([centre[0] - radius * np.cos(a), centre[1] - radius * np.sin(a), head], -1)
    return start, goal


def run_swap(robots: int = 6, split: bool = False, delay_ms: float = 150.0,
             timeout_s: float = 60.0, avoid: str = "orca", out: Any = None) -> dict[str, Any]:
    """One live mirror swap; the numbers (SI units)."""
    import httpx
    import zenoh

    from soccer.fabric import bus
    from soccer.fabric.bus import keys
    from soccer.kernel.messages import Truth, decode
    from soccer.tools import up, up_plan
    from soccer.tools.launch import Launched

    start, goal = mirror_poses(robots)
    port, zport, rport = bus.free_port(), bus.free_port(), bus.free_port(socket.SOCK_DGRAM)
    ep = f"tcp/127.0.0.1:{zport}"
    data = tempfile.mkdtemp(prefix="soccer-swap-")
    half = robots // 2
    spec = ";".join(f"{x:.4f},{y:.4f},{math.degrees(t):.3f}" for x, y, t in start)
    ctl = ["--avoid", avoid] + (["--robots", f"0-{half - 1}"] if split else [])
    opts = up_plan.UpOptions(robots=robots, delay_ms=delay_ms, port=port, listen=ep,
                             radio_port=rport, data_dir=data,
                             extra={"simbot": ["--start", spec, "--ball", ""],
                                    "control": ctl})
    runner = up.Up(up_plan.plan(opts), connect=ep, out=out or io.StringIO(), log_dir=Path(data))
    lock = threading.Lock()
    last: list[Truth | None] = [None]
    closest = [math.inf]
    result: dict[str, Any] = {"robots": robots, "split": split, "delay_ms": delay_ms,
                              "avoid": avoid, "data_dir": data}

    def on_truth(s: zenoh.Sample) -> None:
        m = decode(Truth, s.payload.to_bytes())
        xy = np.array([(r.x, r.y) for r in m.robots])
        d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        with lock:
            last[0] = m
            closest[0] = min(closest[0], float(d.min()))

    def all_at() -> bool:
        with lock:
            m = last[0]
        if m is None:
            return False
        ok = [math.hypot(r.x - goal[r.robot_id, 0], r.y - goal[r.robot_id, 1]) <= POS_TOL_M
              and abs(math.remainder(r.theta - goal[r.robot_id, 2], math.tau)) <= HEAD_TOL_RAD
              for r in m.robots]
        return all(ok)

    second = None
    try:
        runner.start()
        if split:
            second = Launched(
                ["control", "--robots", f"{half}-{robots - 1}", "--connect", ep,
                 "--instance", "second", "--delay-ms", f"{delay_ms:g}", "--avoid", avoid],
                log_path=Path(data) / "control-1.log",
            )
        session = bus.open_session([ep])
        sub = session.declare_subscriber(keys.TRUTH, on_truth)
        if split and not bus.wait_alive(session, keys.alive("control", "second"), 60):
            raise RuntimeError("the second control instance did not come up")
        with lock:
            closest[0] = math.inf  # from the goals on
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
            t0 = time.monotonic()
            for rid in range(robots):
                g = goal[rid]
                http.put(f"/api/robots/{rid}/goal",
                         json={"x": float(g[0]), "y": float(g[1]), "theta": float(g[2])}
                         ).raise_for_status()
        arrived = None
        while time.monotonic() - t0 < timeout_s:
            if all_at():
                arrived = time.monotonic() - t0
                break
            time.sleep(0.02)
        time.sleep(0.3)
        with lock:
            m = last[0]
            result["closest_m"] = closest[0]
        result["all_arrived_s"] = arrived
        result["contacts"] = sum(r.contacts for r in m.robots) if m is not None else None
        sub.undeclare()
        session.close()
    except (up.StartError, RuntimeError) as exc:
        result["error"] = str(exc)
    finally:
        if second is not None:
            second.stop(15)
        runner.shutdown()
    return result


def format_swap(rows: list[dict[str, Any]]) -> str:
    head = (f"{'robots':>6} {'control':<11} {'avoid':<6} {'delay ms':>8} {'closest mm':>10} "
            f"{'contacts':>8} {'all arrived s':>13}")
    lines = [head, "-" * len(head)]
    for r in rows:
        if "error" in r:
            lines.append(f"{r['robots']:>6} error: {r['error']}")
            continue
        arr = r["all_arrived_s"]
        lines.append(
            f"{r['robots']:>6} {'2 instances' if r['split'] else '1 instance':<11} "
            f"{r['avoid']:<6} {r['delay_ms']:>8.0f} {r['closest_m'] * 1000:>10.1f} "
            f"{r['contacts']:>8} {'-' if arr is None else f'{arr:.2f}':>13}")
    return "\n".join(lines)
