"""simbot (thin shell): the simulated world, the robot end of the radio link, the camera.

Threads: physics (fixed rate, main loop), radio receive (firmware + feedback replies),
camera (snapshots at the camera rate, rendered and published `delay` later, stamped with
the true exposure time: soccer/simbot/virtual_camera.py). All behaviour is in
soccer.simbot.world / soccer.simbot.firmware / soccer.simbot.camera.
"""

from __future__ import annotations

import collections
import json
import logging
import math
import threading
import time

import numpy as np
from pydantic import field_validator, model_validator

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.config import ServiceSettings
from soccer.fabric.runner import Run, serve
from soccer.kernel.convert import truth_message
from soccer.kernel.field import FIELD
from soccer.kernel.messages import Truth
from soccer.kernel.robot import RobotParams
from soccer.radio import codec
from soccer.radio.faults import FaultConfig, FaultyTransport
from soccer.radio.transport import Transport, UdpTransport, open_link
from soccer.simbot.firmware import FirmwareBank, FirmwareParams
from soccer.simbot.virtual_camera import camera_loop
from soccer.simbot.world import World, WorldParams

log = logging.getLogger(__name__)


class SimbotSettings(ServiceSettings):
    """`soccer-host simbot` settings (env `SOCCER_...`, TOML table `[simbot]`)."""

    robots: int = 1
    """Number of robots (ids 0..N-1), 1..32."""
    radio: str = "udp://127.0.0.1:9750"
    """The robots' radio end: udp://127.0.0.1:PORT (listens there) or serial:///dev/pts/N."""
    start: str = ""
    """Start poses 'x,y,deg;x,y,deg' (m, m, degrees); default: a grid."""
    ball: str = "1.0,1.0"
    """Ball start 'x,y' (m), or '' for no ball."""
    physics_hz: float = 200.0
    """Physics step rate (>= 200 Hz)."""
    slip: float = 0.03
    """Wheel slip noise (relative std per 1 ms, `soccer.kernel.robot`); the offline default."""
    truth_hz: float = 100.0
    """Publish soccer/sim/truth this often, Hz."""
    watchdog_ms: float = 100.0
    """A robot stops by itself when no valid command came for this long, ms."""
    key_hex: str | None = None
    """HMAC key (hex, 16..64 bytes) of the radio link."""
    faults: str = ""
    """Robot-side link faults (testing), e.g. 'loss=0.3'."""
    fault_seed: int = 1
    """Seed of the injected faults."""
    camera: bool = True
    """Run the virtual camera."""
    camera_id: int = 0
    """Camera id of the published frames (soccer/vision/{id}/frame)."""
    camera_fps: float = 60.0
    """Camera frame rate, Hz."""
    width: int = 1280
    """Frame width, px."""
    height: int = 1024
    """Frame height, px."""
    delay_ms: float = 150.0
    """Sensor delay: a frame is published this long after its exposure, ms."""
    noise_mm: float = 2.0
    """Drawn pose noise, mm."""
    noise_deg: float = 0.57
    """Drawn heading noise, degrees."""
    blur: float = 0.8
    """Blur sigma, px."""
    pixel_noise: float = 3.0
    """Sensor noise, grey-level std."""
    noise_mode: str = "static"
    """static: sensor noise baked into the background once (fast); frame: fresh every frame."""
    shm: bool = True
    """Publish frames from Zenoh shared memory (same-host subscribers: no copy through the
    TCP transport); falls back to plain bytes if SHM is unavailable."""
    seed: int = 0
    """Seed of the simulated noise."""
    pattern: str = "project"
    """Colour pattern the camera draws: "project", "ssl2010" or a JSON MarkerSpec file
    (soccer/vision/marker.py); give vision the same one."""

    @field_validator("noise_mode")
    @classmethod
    def _mode(cls, v: str) -> str:
        if v not in ("static", "frame"):
            raise ValueError("noise_mode must be 'static' or 'frame'")
        return v

    @field_validator("pattern")
    @classmethod
    def _pattern(cls, v: str) -> str:
        from soccer.vision.marker import load_pattern

        load_pattern(v)  # PatternError (a ValueError) says why
        return v

    @field_validator("key_hex")
    @classmethod
    def _key(cls, v: str | None) -> str | None:
        if v:
            codec.parse_key(v)
        return v or None

    @field_validator("robots")
    @classmethod
    def _n(cls, v: int) -> int:
        if not 1 <= v <= 32:
            raise ValueError("robots must be 1..32")
        return v

    @model_validator(mode="after")
    def _check(self) -> SimbotSettings:
        parse_poses(self.start, self.robots)
        if self.physics_hz < 200:
            raise ValueError("physics must step at >= 200 Hz")
        return self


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
    return truth_message(wall, world.ids, world.poses, v, w, world.ball, world.contacts)


class SimbotService:
    """Everything simbot's `main` runs: the world (physics on the main loop), the robot end
    of the radio link (firmware + feedback replies, a thread) and the camera (a thread)."""

    def __init__(self, settings: SimbotSettings, transport: Transport | None = None) -> None:
        self.settings = settings
        ids = list(range(settings.robots))
        key = bytes.fromhex(settings.key_hex) if settings.key_hex else None
        fw_params = FirmwareParams(watchdog_s=settings.watchdog_ms / 1000.0, key=key)
        # feedback counters start at 1 like a real robot's after power-up (no clock, nothing
        # kept): the host follows a reboot by the acknowledged seq (docs/radio-protocol.md)
        self.bank = FirmwareBank(ids, fw_params)
        ball = [float(v) for v in settings.ball.split(",")] if settings.ball.strip() else None
        self.world = World(ids, parse_poses(settings.start, settings.robots), ball,
                           WorldParams(robot=RobotParams(slip=settings.slip)))
        self.rng = np.random.default_rng(settings.seed)
        link = transport or open_link(settings.radio, role="robot")
        if settings.faults and transport is None:
            cfg = FaultConfig.parse(settings.faults)
            link = FaultyTransport(link, tx=cfg, rx=cfg, seed=settings.fault_seed)
        self.link = link
        self.udp = link if isinstance(link, UdpTransport) else getattr(link, "inner", None)
        self.lock = threading.Lock()
        # (wall time, poses, ball) at every physics step and command arrival, for the
        # camera's exposure times: 2.5 s of it at the step rate plus one entry per packet
        self.history: collections.deque[tuple[float, np.ndarray, np.ndarray | None]] = (
            collections.deque(maxlen=int((settings.physics_hz + 120.0) * 2.5))
        )
        self.max_dt = 1.0 / settings.physics_hz
        self.world.t = time.monotonic()  # the world's clock is the monotonic clock
        self.steps = 0
        self.camera_stats = {"frames": 0, "late": 0, "render_s": 0.0, "shm": 0}
        self.closing = threading.Event()  # ends the radio and camera threads

    def advance(self, to: float) -> None:
        """Integrate the world up to monotonic `to` (caller holds `lock`) and stamp the state
        with the wall time it belongs to: commands act from their arrival, and a late loop
        integrates the real elapsed time instead of running behind the wall clock."""
        world, bank = self.world, self.bank
        n = world.advance_to(to, bank.setpoints, self.max_dt, self.rng,
                             lambda dt: bank.step_battery(world.wheels, dt))
        if n:
            self.steps += n
            wall = to + (time.time() - time.monotonic())
            ball = None if world.ball is None else world.ball.copy()
            self.history.append((wall, world.poses.copy(), ball))

    def receive(self) -> None:
        """The robots' radio: firmware on every packet, feedback replies."""
        link, bank = self.link, self.bank
        while not self.closing.is_set():
            try:
                data = link.recv(0.05)
            except Exception:  # noqa: BLE001 - keep the robots' radio alive
                log.exception("radio receive failed")
                self.closing.wait(0.05)
                continue
            if data is None:
                continue
            with self.lock:
                now = time.monotonic()
                self.advance(now)  # the old setpoints drove the wheels until this packet came
                applied = bank.on_packet(data, now)
                replies = [bank.robots[k].feedback(self.world.wheels[k]) for k in applied]
            if replies and isinstance(self.udp, UdpTransport):
                self.udp.reply_to_last_peer()
            for r in replies:
                try:
                    link.send(r)
                except Exception:  # noqa: BLE001
                    log.exception("radio send failed")

    def run(self, run: Run) -> FirmwareBank:
        s = self.settings
        truth_pub: bus.Publisher[Truth] = run.keep(bus.Publisher(run.session, keys.TRUTH))
        threads = [threading.Thread(target=self.receive, name="simbot-rx", daemon=True)]
        if s.camera:
            threads.append(threading.Thread(
                target=camera_loop, name="simbot-camera", daemon=True,
                args=(s, run.session, self.world.ids.copy(), self.history, self.lock,
                      self.closing, self.camera_stats)))
        for t in threads:
            t.start()
        run.announce(f"simbot ready: {s.robots} robots, radio {s.radio}")
        t_start = time.monotonic()
        try:
            self.physics(run, truth_pub)
        finally:
            self.closing.set()
            for t in threads:
                t.join(3)
            self.link.close()
        cs = self.camera_stats
        summary = {
            "packets": self.bank.packets, "applied": self.bank.applied,
            "rx_bad": self.bank.rx_bad,
            "applied_per_robot": {r.robot_id: r.applied for r in self.bank.robots},
            "malformed": dict(sorted(self.bank.malformed.items())), "steps": self.steps,
            "physics_hz_achieved": self.steps / max(1e-9, time.monotonic() - t_start),
            "frames": cs["frames"], "late_frames": cs["late"], "shm_frames": cs["shm"],
            "contacts_per_robot": {int(i): int(c) for i, c in
                                   zip(self.world.ids, self.world.contacts, strict=True)},
            "render_ms_mean": 1000 * cs["render_s"] / max(1, cs["frames"]),
        }
        print(f"simbot final stats: {json.dumps(summary)}", flush=True)
        return self.bank

    def physics(self, run: Run, truth_pub: bus.Publisher[Truth]) -> None:
        """Step the world at `physics_hz` on a drift-free grid, truth every few steps."""
        s = self.settings
        dt = 1.0 / s.physics_hz
        truth_every = max(1, round(s.physics_hz / s.truth_hz))
        with self.lock:
            self.world.t = max(self.world.t, time.monotonic())  # the world starts now
        t0 = time.monotonic()
        k = 0
        while not run.done():
            with self.lock:
                self.advance(time.monotonic())
                truth = (_truth(self.world, self.history[-1][0])
                         if k % truth_every == 0 and self.history else None)
            if truth is not None:
                truth_pub.put(truth)
            k += 1
            next_t = t0 + k * dt
            if time.monotonic() - next_t > 0.5:  # far behind (overloaded): re-anchor the grid
                t0 = time.monotonic() - k * dt
                next_t = t0 + k * dt
            run.wait(next_t - time.monotonic())


def main(
    settings: SimbotSettings,
    *,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
    transport: Transport | None = None,
) -> FirmwareBank:
    """Run the simulated robots and camera until `stop`, SIGINT/SIGTERM or `duration_s`."""
    svc = SimbotService(settings, transport)
    return serve(settings.connect, "simbot", settings.instance, svc.run, stop=stop,
                 ready=ready, duration_s=duration_s, health_file=settings.health_file)
