"""`soccer-host bench camera`: virtual-camera render and publish rate with N robots."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np


def run(robots: int, width: int, height: int, frames: int, publish: bool,
        json_path: Path | None) -> dict[str, Any]:
    from soccer.simbot.camera import Renderer, RenderParams
    from soccer.simbot.service import parse_poses
    from soccer.vision.geometry import CameraModel

    model = CameraModel.virtual(width, height)
    poses = parse_poses("", robots)
    ids = np.arange(robots)
    buf = np.empty((height, width, 3), np.uint8)
    res: dict[str, Any] = {"robots": robots, "width": width, "height": height, "frames": frames}
    for mode in ("frame", "static"):
        params = RenderParams(pose_noise_m=0.002, pose_noise_rad=0.01,
                              pixel_noise_std=3.0 if mode == "frame" else 0.0)
        renderer = Renderer(model, params)  # "static": simbot bakes the noise in once
        rng = np.random.default_rng(0)
        times = []
        for k in range(frames):
            p = poses.copy()
            p[:, 0] += 0.001 * k
            p[:, 2] += 0.01 * k
            t = time.perf_counter()
            renderer.render(p, ids, (1.0, 1.0), rng, out=buf)
            times.append(time.perf_counter() - t)
        arr = np.array(times) * 1000
        res[f"noise_{mode}"] = {
            "render_ms_median": float(np.median(arr)), "render_ms_mean": float(arr.mean()),
            "render_ms_p99": float(np.percentile(arr, 99)),
            "render_fps_max": float(1000 / arr.mean()),
        }
    print("render:", json.dumps(res), flush=True)
    if publish:
        res["publish"] = _publish(renderer, poses, ids, frames, buf)
        print("render+publish through a router to a subscriber:", json.dumps(res["publish"]),
              flush=True)
    if json_path:
        Path(json_path).write_text(json.dumps(res, indent=2))
    return res


def _publish(renderer: Any, poses: np.ndarray, ids: np.ndarray, frames: int,
             buf: np.ndarray) -> dict[str, Any]:
    import zenoh

    from soccer.fabric import bus, router
    from soccer.fabric.bus import keys
    from soccer.kernel.messages import FrameHeader
    rt = router.BackgroundRouter()
    ep = rt.endpoint
    got: list[float] = []
    m = renderer.model
    try:
        with bus.open_session([ep]) as pub_s, bus.open_session([ep]) as sub_s:
            def on(sample: zenoh.Sample) -> None:
                got.append(time.perf_counter())

            sub = sub_s.declare_subscriber(keys.frame(0), on)
            pub = pub_s.declare_publisher(keys.frame(0),
                                          congestion_control=zenoh.CongestionControl.DROP)
            time.sleep(0.5)
            rng = np.random.default_rng(1)
            t0 = time.perf_counter()
            for k in range(frames):
                img = renderer.render(poses, ids, (1.0, 1.0), rng, out=buf)
                hdr = FrameHeader(camera=0, frame=k, t_capture=time.time(), width=m.width,
                                  height=m.height)
                pub.put(img.tobytes(), attachment=hdr.model_dump_json().encode())
            elapsed = time.perf_counter() - t0
            deadline = time.monotonic() + 3
            while len(got) < frames and time.monotonic() < deadline:
                time.sleep(0.02)
            sub.undeclare()
    finally:
        rt.stop()
    return {"frames_put": frames, "frames_received": len(got), "put_fps": frames / elapsed,
            "received_fps": len(got) / max(1e-9, (got[-1] - t0) if got else 1e-9)}


def live(robots: int, width: int, height: int, fps: float, seconds: float, delay_ms: float,
         json_path: Path | None, noise_mode: str = "static", shm: bool = True) -> dict[str, Any]:
    """A real `soccer-host simbot` process: frames received per second by a subscriber and
    the age of each frame on arrival (should be the configured sensor delay)."""
    import socket

    import zenoh

    from soccer.fabric import bus, router
    from soccer.fabric.bus import keys
    from soccer.kernel.messages import FrameHeader, decode
    from soccer.tools.launch import Launched

    rt = router.BackgroundRouter()
    ep = rt.endpoint
    out: list[str] = []
    proc = Launched(
        ["--log-level", "WARNING", "simbot", "--robots",
         str(robots), "--radio", f"udp://127.0.0.1:{bus.free_port(socket.SOCK_DGRAM)}",
         "--connect", ep,
         "--camera-fps", f"{fps:g}", "--width", str(width), "--height", str(height),
         "--delay-ms", f"{delay_ms:g}", "--duration", f"{seconds + 4:g}",
         "--noise-mode", noise_mode, "--shm" if shm else "--no-shm"],
        on_line=out.append,
    )
    arrivals: list[tuple[float, float, int, int]] = []
    try:
        with bus.open_session([ep]) as s:
            def on(sample: zenoh.Sample) -> None:
                now = time.time()
                att = sample.attachment
                if att is None:
                    return
                h = decode(FrameHeader, att.to_bytes())
                arrivals.append((now, now - h.t_capture, h.frame, len(sample.payload)))

            sub = s.declare_subscriber(keys.frame(0), on)
            if not proc.wait_alive(s, keys.alive("simbot", "0"), 60):
                raise RuntimeError("simbot did not start")
            time.sleep(1.5 + delay_ms / 1000)  # warm-up
            n0 = len(arrivals)
            t0 = time.time()
            time.sleep(seconds)
            n1 = len(arrivals)
            t1 = time.time()
            sub.undeclare()
        proc.proc.wait(30)  # it ends by itself (--duration): its final stats line
    finally:
        proc.stop()
        rt.stop()
    win = arrivals[n0:n1]
    ages = np.array([a[1] for a in win]) * 1000 if win else np.zeros(1)
    frames = [a[2] for a in win]
    gaps = int(sum(max(0, b - a - 1) for a, b in zip(frames, frames[1:], strict=False)))
    summary = next((ln for ln in out if ln.startswith("simbot final stats:")), "")
    res = {
        "robots": robots, "width": width, "height": height, "target_fps": fps,
        "noise_mode": noise_mode, "shm": shm, "seconds": seconds,
        "received_fps": len(win) / (t1 - t0),
        "frame_numbers_skipped": gaps,
        "age_on_arrival_ms_p50": float(np.percentile(ages, 50)),
        "age_on_arrival_ms_p99": float(np.percentile(ages, 99)),
        "configured_delay_ms": delay_ms,
        "payload_bytes": win[0][3] if win else 0,
        "simbot": json.loads(summary.split(":", 1)[1]) if summary else None,
    }
    print("live simbot camera:", json.dumps(res), flush=True)
    if json_path:
        Path(json_path).write_text(json.dumps(res, indent=2))
    return res
