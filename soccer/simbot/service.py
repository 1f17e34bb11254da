"""simbot (thin shell): the simulated world, the robot end of the radio link, the camera.

Threads: physics (fixed rate, main loop), radio receive (firmware + feedback replies),
camera (snapshots at the camera rate, rendered and published `delay` later, stamped with
the true exposure time). All behaviour is in soccer.simbot.world /
soccer.simbot.firmware / soccer.simbot.camera.
"""

from __future__ import annotations

import collections
import json
import logging
import math
import threading
import time

import numpy as np
from pydantic import field_validator

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.config import ServiceSettings, stop_event
from soccer.kernel.field import FIELD
from soccer.kernel.messages import FrameHeader, Truth, TruthBall, TruthRobot
from soccer.kernel.robot import RobotParams
from soccer.radio.faults import FaultConfig, FaultyTransport
from soccer.radio.transport import Transport, UdpTransport, open_link
from soccer.simbot.firmware import FirmwareBank, FirmwareParams
from soccer.simbot.world import World, WorldParams

log = logging.getLogger(__name__)


class SimbotSettings(ServiceSettings):
    robots: int = 1
    radio: str = "udp://127.0.0.1:9750"
    start: str = ""  # "x,y,deg;x,y,deg" (m, m, degrees); default: a grid
    ball: str = "1.0,1.0"  # "x,y" m, or "" for no ball
    physics_hz: float = 200.0
    slip: float = 0.03
    """Wheel slip noise (relative std per 1 ms, `soccer.kernel.robot`); the offline default."""
    truth_hz: float = 100.0
    watchdog_ms: float = 100.0
    key_hex: str | None = None
    faults: str = ""  # robot-side link faults (testing)
    fault_seed: int = 1
    camera: bool = True
    camera_id: int = 0
    camera_fps: float = 60.0
    width: int = 1280
    height: int = 1024
    delay_ms: float = 150.0
    noise_mm: float = 2.0
    noise_deg: float = 0.57
    blur: float = 0.8
    pixel_noise: float = 3.0
    noise_mode: str = "static"  # "static": baked into the background once (cheap); "frame"
    shm: bool = True  # publish frames from Zenoh shared memory (same-host subscribers: no copy
    # through the TCP transport); falls back to plain bytes if SHM is unavailable
    seed: int = 0

    @field_validator("noise_mode")
    @classmethod
    def _mode(cls, v: str) -> str:
        if v not in ("static", "frame"):
            raise ValueError("noise_mode must be 'static' or 'frame'")
        return v

    @field_validator("robots")
    @classmethod
    def _n(cls, v: int) -> int:
        if not 1 <= v <= 32:
            raise ValueError("robots must be 1..32")
        return v


def parse_poses(spec: str, n: int) -> np.ndarray:
    """'x,y,deg;x,y,deg' -> (n, 3) poses (m, m, rad); missing ones on a grid."""
    poses = []
    for part in [p for p in spec.split(";") if p.strip()]:
        vals = [float(v) for v in part.split(",")]
        if len(vals) != 3:
            raise ValueError(f"pose {part!r} is not x,y,deg")
        poses.append((vals[0], vals[1], math.radians(vals[2])))
    if len(poses) > n:
        raise ValueError(f"{len(poses)} start poses for {n} robots")
    k = len(poses)
    cols = 6
    while len(poses) < n:
        i = len(poses) - k
        poses.append((FIELD.x_min + 0.3 + 0.5 * (i % cols), FIELD.y_min + 0.3 + 0.5 * (i // cols),
                      0.0))
    return np.array(poses, float).reshape(n, 3)


def _truth(world: World, wall: float) -> Truth:
    v, w = world.velocity()
    p = world.poses
    c = world.contacts
    return Truth(
        t=wall,
        robots=[TruthRobot(robot_id=int(i), x=float(p[k, 0]), y=float(p[k, 1]),
                           theta=float(p[k, 2]), v=float(v[k]), omega=float(w[k]),
                           contacts=int(c[k]))
                for k, i in enumerate(world.ids)],
        ball=None if world.ball is None else TruthBall(x=float(world.ball[0]),
                                                       y=float(world.ball[1])),
    )


def main(
    settings: SimbotSettings,
    *,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
    transport: Transport | None = None,
) -> FirmwareBank:
    stop = stop_event(stop)
    ids = list(range(settings.robots))
    key = bytes.fromhex(settings.key_hex) if settings.key_hex else None
    fw_params = FirmwareParams(watchdog_s=settings.watchdog_ms / 1000.0, key=key)
    fb_start = int(time.time() * 1000) & 0xFFFFFFFF if key else 0
    bank = FirmwareBank(ids, fw_params, fb_seq_start=fb_start)
    ball = [float(v) for v in settings.ball.split(",")] if settings.ball.strip() else None
    world = World(ids, parse_poses(settings.start, settings.robots), ball,
                  WorldParams(robot=RobotParams(slip=settings.slip)))
    rng = np.random.default_rng(settings.seed)
    link = transport or open_link(settings.radio, role="robot")
    if settings.faults and transport is None:
        cfg = FaultConfig.parse(settings.faults)
        link = FaultyTransport(link, tx=cfg, rx=cfg, seed=settings.fault_seed)
    udp = link if isinstance(link, UdpTransport) else getattr(link, "inner", None)
    lock = threading.Lock()
    # (wall time, poses, ball) at every physics step and command arrival, for the camera's
    # exposure times: 2.5 s of it at the step rate plus one entry per command packet
    history: collections.deque[tuple[float, np.ndarray, np.ndarray | None]] = collections.deque(
        maxlen=int((settings.physics_hz + 120.0) * 2.5)
    )
    max_dt = 1.0 / settings.physics_hz
    world.t = time.monotonic()  # the world's clock is the monotonic clock
    steps = [0]

    def advance(to: float) -> None:
        """Integrate the world up to monotonic `to` (caller holds `lock`) and stamp the state
        with the wall time it belongs to: commands act from their arrival, and a late loop
        integrates the real elapsed time instead of running behind the wall clock."""
        n = world.advance_to(to, bank.setpoints, max_dt, rng,
                             lambda dt: bank.step_battery(world.wheels, dt))
        if n:
            steps[0] += n
            wall = to + (time.time() - time.monotonic())
            ball = None if world.ball is None else world.ball.copy()
            history.append((wall, world.poses.copy(), ball))

    def receiver() -> None:
        while not stop.is_set():
            try:
                data = link.recv(0.05)
            except Exception:  # noqa: BLE001 - keep the robots' radio alive
                log.exception("radio receive failed")
                time.sleep(0.05)
                continue
            if data is None:
                continue
            with lock:
                now = time.monotonic()
                advance(now)  # the old setpoints drove the wheels until this packet came
                applied = bank.on_packet(data, now)
                replies = [bank.robots[k].feedback(world.wheels[k]) for k in applied]
            if replies and isinstance(udp, UdpTransport):
                udp.reply_to_last_peer()
            for r in replies:
                try:
                    link.send(r)
                except Exception:  # noqa: BLE001
                    log.exception("radio send failed")

    with bus.open_session(settings.connect) as session:
        truth_pub: bus.Publisher[Truth] = bus.Publisher(session, keys.TRUTH)
        threads = [threading.Thread(target=receiver, name="simbot-rx", daemon=True)]
        camera_stats = {"frames": 0, "late": 0, "render_s": 0.0, "shm": 0}
        if settings.camera:
            threads.append(threading.Thread(
                target=_camera_loop, name="simbot-camera", daemon=True,
                args=(settings, session, world.ids.copy(), history, lock, stop, camera_stats)))
        for t in threads:
            t.start()
        token = session.liveliness().declare_token(keys.alive("simbot", settings.instance))
        print(f"simbot ready: {settings.robots} robots, radio {settings.radio}", flush=True)
        if ready is not None:
            ready.set()
        dt = 1.0 / settings.physics_hz
        truth_every = max(1, round(settings.physics_hz / settings.truth_hz))
        with lock:
            world.t = max(world.t, time.monotonic())  # the world starts now (not at set-up)
        t0 = t_start = time.monotonic()
        k = 0
        while not stop.is_set():
            if duration_s is not None and time.monotonic() - t0 >= duration_s:
                break
            with lock:
                advance(time.monotonic())
                truth = _truth(world, history[-1][0]) if k % truth_every == 0 and history else None
            if truth is not None:
                truth_pub.put(truth)
            k += 1
            next_t = t0 + k * dt
            if time.monotonic() - next_t > 0.5:  # far behind (overloaded): re-anchor the grid
                t0 = time.monotonic() - k * dt
                next_t = t0 + k * dt
            stop.wait(max(0.0, next_t - time.monotonic()))
        stop.set()
        for t in threads:
            t.join(3)
        token.undeclare()
        link.close()
        summary = {
            "packets": bank.packets, "applied": bank.applied, "rx_bad": bank.rx_bad,
            "applied_per_robot": {r.robot_id: r.applied for r in bank.robots},
            "malformed": dict(sorted(bank.malformed.items())), "steps": steps[0],
            "physics_hz_achieved": steps[0] / max(1e-9, time.monotonic() - t_start),
            "frames": camera_stats["frames"], "late_frames": camera_stats["late"],
            "shm_frames": camera_stats["shm"],
            "contacts_per_robot": {int(i): int(c)
                                   for i, c in zip(world.ids, world.contacts, strict=True)},
            "render_ms_mean": 1000 * camera_stats["render_s"] / max(1, camera_stats["frames"]),
        }
        print(f"simbot final stats: {json.dumps(summary)}", flush=True)
    return bank


def _pose_at(history: collections.deque, t: float) -> tuple[np.ndarray, np.ndarray | None] | None:
    """World state at wall time t: linear interpolation between physics steps."""
    if not history:
        return None
    for i in range(len(history) - 1, -1, -1):
        if history[i][0] <= t:
            t0, p0, b0 = history[i]
            if i + 1 < len(history):
                t1, p1, b1 = history[i + 1]
                a = (t - t0) / (t1 - t0) if t1 > t0 else 0.0
                p = p0 + a * (p1 - p0)
                p[:, 2] = p0[:, 2] + a * np.angle(np.exp(1j * (p1[:, 2] - p0[:, 2])))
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


def _camera_loop(settings, session, ids, history, lock, stop, stats) -> None:  # noqa: ANN001
    import zenoh

    from soccer.simbot.camera import Renderer, RenderParams
    from soccer.vision.geometry import CameraModel

    model = CameraModel.virtual(settings.width, settings.height)
    per_frame = settings.noise_mode == "frame"
    params = RenderParams(
        pixel_noise_std=settings.pixel_noise if per_frame else 0.0, blur_sigma_px=settings.blur,
        pose_noise_m=settings.noise_mm / 1000.0, pose_noise_rad=math.radians(settings.noise_deg),
        noise_seed=settings.seed,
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
            state = _pose_at(history, t_capture)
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
