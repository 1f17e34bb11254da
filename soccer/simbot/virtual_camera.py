"""simbot's virtual camera thread: the world's state at each exposure time, rendered
(soccer/simbot/camera.py) and published on `soccer/vision/{id}/frame` `delay` later,
stamped with the true exposure time; frames go through Zenoh shared memory when it is
available. Started by soccer/simbot/service.py.
"""

from __future__ import annotations

import collections
import logging
import math
import time

import numpy as np

from soccer.fabric.bus import keys
from soccer.kernel.kinematics import interpolate_poses
from soccer.kernel.messages import FrameHeader

log = logging.getLogger(__name__)


def pose_at(history: collections.deque, t: float) -> tuple[np.ndarray, np.ndarray | None] | None:
    """World state at wall time t: linear interpolation between physics steps."""
    if not history:
        return None
    for i in range(len(history) - 1, -1, -1):
        if history[i][0] <= t:
            t0, p0, b0 = history[i]
            if i + 1 < len(history):
                t1, p1, b1 = history[i + 1]
                a = (t - t0) / (t1 - t0) if t1 > t0 else 0.0
                p = interpolate_poses(p0, p1, np.full(len(p0), a))
                return p, b0 if b0 is None or b1 is None else b0 + a * (b1 - b0)
            return p0.copy(), b0
    return history[0][1].copy(), history[0][2]


def _shm_provider(nbytes: int):  # noqa: ANN202 - zenoh.shm is an unstable API
    try:
        from zenoh import shm

        return shm.ShmProvider.default_backend(nbytes * 8)  # up to 8 frames in flight
    except Exception as exc:  # noqa: BLE001
        log.warning("zenoh shared memory unavailable (%s); frames go as plain bytes", exc)
        return None


def _shm_payload(provider, img: np.ndarray):  # noqa: ANN001, ANN202
    """The frame in a fresh SHM buffer, or None when the pool is exhausted."""
    import zenoh
    from zenoh import shm

    try:
        sbuf = provider.alloc(img.nbytes, shm.GarbageCollect())
        sbuf[0 : img.nbytes] = bytearray(img.data)
        return zenoh.ZBytes(sbuf)
    except Exception:  # noqa: BLE001 - pool full / unsupported: plain bytes this time
        return None


def camera_loop(settings, session, ids, history, lock, stop, stats) -> None:  # noqa: ANN001
    """Render and publish frames until `stop` (see the module doc); counts into `stats`."""
    import zenoh

    from soccer.simbot.camera import Renderer, RenderParams
    from soccer.vision.geometry import CameraModel

    model = CameraModel.virtual(settings.width, settings.height)
    per_frame = settings.noise_mode == "frame"
    params = RenderParams(
        pixel_noise_std=settings.pixel_noise if per_frame else 0.0, blur_sigma_px=settings.blur,
        pose_noise_m=settings.noise_mm / 1000.0, pose_noise_rad=math.radians(settings.noise_deg),
        noise_seed=settings.seed, pattern=settings.pattern,
    )
    renderer = Renderer(model, params)
    if not per_frame and settings.pixel_noise > 0:
        # cheap noise: one fixed sensor-noise pattern baked into the background; the per-frame
        # variation is the pose noise and the anti-aliased edges (saves two full-frame passes)
        n = np.random.default_rng(settings.seed).normal(0.0, settings.pixel_noise,
                                                        renderer.background.shape)
        renderer.background = np.clip(renderer.background + np.rint(n), 0, 255).astype(np.uint8)
    rng = np.random.default_rng(settings.seed + 7)
    pub = session.declare_publisher(
        keys.frame(settings.camera_id), congestion_control=zenoh.CongestionControl.DROP
    )
    period = 1.0 / settings.camera_fps
    delay = settings.delay_ms / 1000.0
    buf = np.empty((settings.height, settings.width, 3), np.uint8)
    provider = _shm_provider(buf.nbytes) if settings.shm else None
    render_est = 0.01
    frame = 0
    t_first = time.time() + 0.05
    while not stop.is_set():
        t_capture = t_first + frame * period
        # render just before the frame is due: t_capture + delay (pixels depend only on state)
        due = t_capture + delay
        wait = due - render_est - time.time()
        if wait > 0:
            if stop.wait(wait):
                break
        with lock:
            state = pose_at(history, t_capture)
        if state is None:
            frame += 1
            continue
        poses, ball = state
        t_r = time.perf_counter()
        img = renderer.render(poses, ids, ball, rng, out=buf)
        render = time.perf_counter() - t_r
        render_est = 0.9 * render_est + 0.1 * render
        hdr = FrameHeader(camera=settings.camera_id, frame=frame, t_capture=t_capture,
                          width=settings.width, height=settings.height, pixel_format="bgr8")
        now = time.time()
        if now < due:
            stop.wait(due - now)
        payload = _shm_payload(provider, img) if provider is not None else None
        if payload is None:
            payload = img.tobytes()
        else:
            stats["shm"] += 1
        pub.put(payload, attachment=hdr.model_dump_json().encode())
        stats["frames"] += 1
        stats["render_s"] += render
        frame += 1
        behind = time.time() - (t_first + frame * period + delay)
        if behind > period:  # cannot keep up: skip exposures, never publish a wrong stamp
            skip = int(behind / period)
            stats["late"] += skip
            frame += skip
