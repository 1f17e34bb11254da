"""simbot service in-process on a real router: truth, camera frames, firmware on a memory link."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.config import ConfigError, load_settings
from soccer.kernel.messages import FrameHeader, Truth, decode
from soccer.radio import codec
from soccer.radio.transport import MemoryTransport
from soccer.simbot import service
from tests.conftest import wait_until


def test_parse_poses() -> None:
    p = service.parse_poses("0,0,0;2,2,90", 3)
    assert p.shape == (3, 3) and np.isclose(p[1, 2], np.pi / 2)
    with pytest.raises(ValueError):
        service.parse_poses("1,2", 1)
    with pytest.raises(ValueError):
        service.parse_poses("0,0,0;1,1,1", 1)


def test_bad_settings_fail_clearly() -> None:
    with pytest.raises(ConfigError):
        load_settings(service.SimbotSettings, robots=40)
    with pytest.raises(ConfigError):
        load_settings(service.SimbotSettings, noise_mode="bogus")


def test_simbot_truth_frames_and_radio(router_endpoint: str, session) -> None:  # noqa: ANN001
    host_end, robot_end = MemoryTransport.pair()
    settings = load_settings(
        service.SimbotSettings, connect=[router_endpoint], robots=2, start="0,0,0;1,1,90",
        camera=True, width=320, height=256, camera_fps=30.0, delay_ms=100.0, seed=1,
    )
    frames: list[tuple[float, FrameHeader, int, bytes]] = []
    truth: list[Truth] = []
    lock = threading.Lock()

    def on_frame(sample) -> None:  # noqa: ANN001
        h = decode(FrameHeader, sample.attachment.to_bytes())
        with lock:
            frames.append((time.time(), h, len(sample.payload), sample.payload.to_bytes()))

    sub = session.declare_subscriber(keys.frame(0), on_frame)
    bus.subscribe(session, keys.TRUTH, Truth, lambda k, m: truth.append(m))
    stop, ready = threading.Event(), threading.Event()
    th = threading.Thread(target=service.main, args=(settings,),
                          kwargs={"stop": stop, "ready": ready, "transport": robot_end},
                          daemon=True)
    th.start()
    try:
        assert ready.wait(30)
        assert bus.wait_alive(session, keys.alive("simbot", "0"), 10)
        # drive robot 0 straight at 0.2 m/s over the memory radio link for 1 s
        t0 = time.time()
        seq = 0
        while time.time() - t0 < 1.0:
            pkt = codec.CommandPacket(seq, (codec.WheelEntry(0, 10.0, 10.0),))
            host_end.send(codec.encode_command(pkt))
            seq += 1
            time.sleep(1 / 60)
        fb = host_end.recv(2.0)
        got = codec.decode(fb) if fb else None
        assert isinstance(got, codec.FeedbackPacket) and got.robot_id == 0
        assert wait_until(lambda: len(frames) >= 10, 20)
        assert wait_until(lambda: any(m.t > t0 + 1.5 for m in truth), 10)
    finally:
        stop.set()
        th.join(10)
        sub.undeclare()
    last = [m for m in truth if m.t < t0 + 1.0][-1]
    r0 = last.robots[0]
    assert 0.1 < r0.x < 0.25 and abs(r0.y) < 0.02 and abs(r0.v - 0.2) < 0.02
    after = [m for m in truth if m.t > t0 + 1.4][-1]
    assert abs(after.robots[0].v) < 1e-3  # link went quiet -> watchdog stopped it
    assert last.robots[1].x == 1.0 and last.ball is not None
    with lock:
        fr = list(frames)
    for t_arr, h, n, _payload in fr:
        assert (h.width, h.height, h.pixel_format) == (320, 256, "bgr8")
        assert n == h.nbytes == 320 * 256 * 3
        assert 0.09 < t_arr - h.t_capture < 0.5  # published about delay_ms after exposure
    nums = [h.frame for _, h, _, _ in fr]
    assert nums == sorted(nums) and len(set(nums)) == len(nums)
    img = np.frombuffer(fr[-1][3], np.uint8).reshape(256, 320, 3)
    assert img.std() > 5  # real pixels: field, lines, markers
