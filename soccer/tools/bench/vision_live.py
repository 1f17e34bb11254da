"""`bench vision-live`: simbot's virtual camera -> the vision service, end to end.

Starts an in-process Zenoh router, `soccer-host simbot` (camera on, no radio traffic,
so the robots stand still) and `soccer-host vision` as real processes, then scores
what vision publishes against `soccer/sim/truth` at the same `t_capture`:

- added latency = t_sent - t_capture - simulated sensor delay (what vision itself costs:
  transport of the frame, decoding, detection, publishing), p50 / p99;
- position / heading error against the truth pose nearest to t_capture;
- poses per frame, wrong ids.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from bisect import bisect_left
from pathlib import Path
from typing import Any

import numpy as np

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.convert import truth_poses
from soccer.kernel.kinematics import wrap_angle
from soccer.kernel.messages import Pose, Truth
from soccer.tools.launch import Launched


def spread_poses(n: int) -> str:
    """simbot --start spec: n robots on a jittered grid over the field, varied headings."""
    rng = np.random.default_rng(n)
    cols = 6
    out = []
    for i in range(n):
        x = -0.7 + 0.62 * (i % cols) + rng.uniform(-0.1, 0.1)
        y = -0.3 + 0.62 * (i // cols) + rng.uniform(-0.1, 0.1)
        out.append(f"{x:.3f},{y:.3f},{rng.uniform(-180, 180):.1f}")
    return ";".join(out)


def run_live(
    robots: int = 22, seconds: float = 10.0, delay_ms: float = 150.0, noise_mm: float = 2.0,
    noise_deg: float = 0.57, fps: float = 60.0, log_dir: Path | None = None,
    pattern: str = "project",
) -> dict[str, Any]:
    """`pattern`: the marker pattern simbot draws and vision decodes (docs/vision.md)."""
    from soccer.fabric import router

    rt = router.BackgroundRouter()
    endpoint = rt.endpoint
    log_dir = log_dir or Path(os.environ.get("TMPDIR", "/tmp"))
    procs: list[Launched] = []
    truth_t: list[float] = []
    truth_p: list[dict[int, tuple[float, float, float]]] = []
    poses: list[Pose] = []
    lock = threading.Lock()

    def on_truth(_k: str, m: Truth) -> None:
        with lock:
            truth_t.append(m.t)
            truth_p.append(truth_poses(m))

    def on_pose(_k: str, m: Pose) -> None:
        with lock:
            poses.append(m)

    def spawn(name: str, *args: str) -> Launched:
        procs.append(Launched(args, log_path=log_dir / f"vision-live-{name}.log"))
        return procs[-1]

    session = bus.open_session([endpoint])
    try:
        subs = [bus.subscribe(session, keys.TRUTH, Truth, on_truth),
                bus.subscribe(session, keys.ALL_POSES, Pose, on_pose)]
        vision = spawn("vision", "vision", "--camera", "0", "--source", "zenoh",
                       "--connect", endpoint, "--pattern", pattern)
        if not vision.wait_alive(session, keys.alive("vision", "0"), 60):
            raise RuntimeError(f"vision did not become ready (log in {log_dir})")
        spawn("simbot", "simbot", "--robots", str(robots), "--connect", endpoint,
              "--radio", f"udp://127.0.0.1:{bus.free_port(socket.SOCK_DGRAM)}",
              "--start", spread_poses(robots), "--delay-ms", str(delay_ms),
              "--noise-mm", str(noise_mm), "--noise-deg", str(noise_deg),
              "--camera-fps", str(fps), "--pattern", pattern)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not poses:
            time.sleep(0.05)
        if not poses:
            raise RuntimeError(f"no poses from vision within 60 s (logs in {log_dir})")
        with lock:
            poses.clear()
        time.sleep(seconds)
        with lock:
            got, tt, tp = list(poses), list(truth_t), list(truth_p)
        bus.close_quietly(subs)
    finally:
        for p in reversed(procs):
            p.stop()
        session.close()
        rt.stop()
    res = score(got, tt, tp, robots, delay_ms / 1000.0, seconds, fps)
    res["pattern"] = pattern
    for name in ("vision", "simbot"):
        text = (log_dir / f"vision-live-{name}.log").read_text(errors="replace").splitlines()
        key = "stopped:" if name == "vision" else "simbot stats:"
        lines = [ln for ln in text if key in ln]
        res[f"{name}_log"] = lines[-1].split(key, 1)[1].strip() if lines else ""
    return res


def score(poses: list[Pose], truth_t: list[float],
          truth_p: list[dict[int, tuple[float, float, float]]], robots: int, delay_s: float,
          seconds: float, fps: float) -> dict[str, Any]:
    lat, pos_err, head_err, wrong = [], [], [], 0
    frames: dict[int, set[int]] = {}
    for p in poses:
        frames.setdefault(p.frame, set()).add(p.robot_id)
        lat.append(p.t_sent - p.t_capture - delay_s)
        if not truth_t:
            continue
        k = min(max(bisect_left(truth_t, p.t_capture), 0), len(truth_t) - 1)
        if k > 0 and abs(truth_t[k - 1] - p.t_capture) < abs(truth_t[k] - p.t_capture):
            k -= 1
        tr = truth_p[k].get(p.robot_id)
        if tr is None:
            wrong += 1
            continue
        e = float(np.hypot(p.x - tr[0], p.y - tr[1]))
        if e > 0.02:
            wrong += 1
            continue
        pos_err.append(e)
        head_err.append(abs(float(wrap_angle(p.theta - tr[2]))))
    la = np.array(lat or [np.nan]) * 1e3
    pe = np.array(pos_err or [np.nan]) * 1e3
    he = np.degrees(np.array(head_err or [np.nan]))
    per_frame = [len(v) for v in frames.values()]
    return {
        "robots": robots, "seconds": seconds, "camera_fps": fps, "delay_ms": delay_s * 1e3,
        "poses": len(poses), "frames_with_poses": len(frames),
        "frames_per_s": len(frames) / seconds if seconds else 0.0,
        "poses_per_frame_mean": float(np.mean(per_frame)) if per_frame else 0.0,
        "frames_with_all_robots": sum(1 for n in per_frame if n == robots),
        "wrong_id": wrong,
        "added_latency_p50_ms": float(np.percentile(la, 50)),
        "added_latency_p99_ms": float(np.percentile(la, 99)),
        "added_latency_max_ms": float(la.max()),
        "pos_err_p95_mm": float(np.percentile(pe, 95)),
        "heading_err_p95_deg": float(np.percentile(he, 95)),
    }
