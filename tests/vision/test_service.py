"""The vision service over real Zenoh: frames in, poses out; bad input; bad config."""

from __future__ import annotations

import json
import logging
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.config import ConfigError
from soccer.kernel.messages import Ball, Pose
from soccer.simbot.camera import Renderer, RenderParams
from soccer.tools.bench.vision import make_scene
from soccer.vision.geometry import CameraModel
from soccer.vision.service import VisionSettings, main
from soccer.vision.sources import frame_sample
from tests.conftest import wait_until

W, H = 1280, 1024


class Collector:
    def __init__(self, session) -> None:
        self.lock = threading.Lock()
        self.poses: list[tuple[Pose, float]] = []
        self.balls: list[Ball] = []
        self.subs = [
            bus.subscribe(session, keys.ALL_POSES, Pose, self._pose),
            bus.subscribe(session, keys.BALL, Ball, lambda _k, m: self._add(self.balls, m)),
        ]

    def _pose(self, _key: str, msg: Pose) -> None:
        with self.lock:
            self.poses.append((msg, time.time()))

    def _add(self, lst: list, msg: object) -> None:
        with self.lock:
            lst.append(msg)

    def frames(self) -> set[int]:
        with self.lock:
            return {p.frame for p, _ in self.poses}


def _start(settings: VisionSettings):
    stop, ready = threading.Event(), threading.Event()
    result: dict[str, object] = {}

    def run() -> None:
        try:
            result["stats"] = main(settings, stop=stop, ready=ready, duration_s=60)
        except BaseException as exc:  # noqa: BLE001 - reported to the test
            result["error"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    assert wait_until(lambda: ready.is_set() or "error" in result, 20), "vision not ready"
    assert "error" not in result, result
    return stop, t, result


def _put_frame(session, img, camera: int, frame: int, t_capture: float) -> None:
    payload, att = frame_sample(img, camera, frame, t_capture)
    session.put(keys.frame(camera), payload, attachment=att)


def _put_until(pred, put, timeout_s: float = 15.0) -> bool:
    """Publish until `pred` holds (the service's subscription may still be propagating)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        put()
        if wait_until(pred, 0.5):
            return True
    return bool(pred())


def test_frames_to_poses_end_to_end_with_bad_frames_in_between(
    router_endpoint: str, session, caplog
) -> None:
    caplog.set_level(logging.INFO)
    cam = 3
    stop, thread, result = _start(
        VisionSettings(connect=[router_endpoint], camera=cam, source="zenoh")
    )
    col = Collector(session)
    assert bus.wait_alive(session, keys.alive("vision", str(cam)), 10)
    rend = Renderer(CameraModel.virtual(W, H), RenderParams())
    rng = np.random.default_rng(4)
    truth = {}
    for f in range(12):
        if f == 4:  # malformed frames: no header, garbage header, wrong payload size
            session.put(keys.frame(cam), b"\x00" * 100)
            session.put(keys.frame(cam), b"\x00" * 100, attachment=b"{not json")
            _, att = frame_sample(np.zeros((H, W, 3), np.uint8), cam, 99, time.time())
            session.put(keys.frame(cam), b"\x00" * 100, attachment=att)
        sc = make_scene(rng, edge_robots=0)
        truth[f] = sc
        img = rend.render(sc.poses, sc.ids, sc.ball, rng)
        assert _put_until(lambda f=f: f in col.frames(),
                          lambda f=f, img=img: _put_frame(session, img, cam, f, time.time())), f
    assert wait_until(lambda: len({(p.frame, p.robot_id) for p, _ in col.poses}) >= 12 * 22, 10)
    stop.set()
    thread.join(20)
    stats = result["stats"]
    assert stats.frames >= 12 and stats.bad_frames == 3  # type: ignore[attr-defined]
    assert "dropped a malformed frame" in caplog.text
    lat = []
    for p, _t_rx in col.poses:
        sc = truth[p.frame]
        k = list(sc.ids).index(p.robot_id)
        assert np.hypot(p.x - sc.poses[k, 0], p.y - sc.poses[k, 1]) < 0.005
        assert p.camera == cam and 0 < p.confidence <= 1
        assert p.t_sent >= p.t_capture
        lat.append(p.t_sent - p.t_capture)
    per_frame = {f: {p.robot_id for p, _ in col.poses if p.frame == f} for f in truth}
    assert all(per_frame[f] == set(truth[f].ids.tolist()) for f in truth)
    assert {b.frame for b in col.balls} == set(truth) and all(b.camera == cam for b in col.balls)
    print(f"vision added latency t_sent - t_capture: p50 {np.percentile(lat, 50) * 1e3:.1f} ms, "
          f"p99 {np.percentile(lat, 99) * 1e3:.1f} ms; service: {stats.latency_ms}")


def test_wrong_size_frames_are_logged_and_skipped(router_endpoint: str, session, tmp_path,
                                                   caplog) -> None:
    caplog.set_level(logging.INFO)
    cal = tmp_path / "cam.json"
    CameraModel.virtual(W, H).save(cal)
    stop, thread, result = _start(
        VisionSettings(connect=[router_endpoint], camera=0, calibration=cal)
    )
    col = Collector(session)
    rng = np.random.default_rng(1)
    small = Renderer(CameraModel.virtual(640, 480)).render([[0, 0, 0]], [1], None, rng)
    assert _put_until(lambda: "640x480 but the calibration is for 1280x1024" in caplog.text,
                      lambda: _put_frame(session, small, 0, 0, time.time()))
    big = Renderer(CameraModel.virtual(W, H)).render([[0, 0, 0]], [1], None, rng)
    assert _put_until(lambda: 1 in col.frames(),
                      lambda: _put_frame(session, big, 0, 1, time.time()))
    stop.set()
    thread.join(20)
    assert result["stats"].bad_frames >= 1  # type: ignore[attr-defined]
    assert all(p.frame == 1 for p, _ in col.poses)  # nothing from the wrong-size frame


@pytest.mark.parametrize(
    "content, message",
    [
        (None, "cal.json does not exist: make it with `soccer-host vision calibrate-"),
        ("dir", "cannot read calibration"),
        ("{nope", "not valid JSON"),
        (json.dumps({"image_size": [1280, 1024]}), "camera_matrix"),
        (json.dumps({"image_size": [1280, 1024], "camera_matrix": [[1, 0], [0, 1]]}), "shape"),
        (json.dumps({"image_size": [1280, 1024], "camera_matrix": np.eye(3).tolist()}),
         "no homography"),
    ],
)
def test_bad_calibration_fails_fast(tmp_path: Path, content: str | None, message: str,
                                    capsys) -> None:
    cal = tmp_path / "cal.json"
    if content == "dir":  # what an engine's bind mount of a missing path used to make
        cal.mkdir()
    elif content is not None:
        cal.write_text(content)
    with pytest.raises(ConfigError):
        main(VisionSettings(connect=["tcp/127.0.0.1:1"], calibration=cal), duration_s=1)
    assert message in capsys.readouterr().err


def test_bad_calibration_from_the_command_line(procs, tmp_path: Path) -> None:
    cal = tmp_path / "cal.json"
    cal.write_text("[1, 2")
    p = procs("vision", "--calibration", str(cal), "--connect", "tcp/127.0.0.1:1")
    assert p.p.wait(60) == 2
    assert "not valid JSON" in p.output()
    q = procs("vision", "--source", "dir:/nonexistent/folder", "--connect", "tcp/127.0.0.1:1")
    assert q.p.wait(60) == 2
    assert "not a folder" in q.output()


def test_dir_source_replays_images_and_skips_unreadable_ones(
    router_endpoint: str, session, tmp_path: Path, caplog
) -> None:
    caplog.set_level(logging.INFO)
    rend = Renderer(CameraModel.virtual(W, H), RenderParams())
    rng = np.random.default_rng(2)
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"f{i}.png"),
                    rend.render([[0.1 * i, 0.0, 0.0], [1.0, 1.0, 1.0]], [i, 20], None, rng))
    (tmp_path / "f1b.png").write_bytes(b"not an image")
    col = Collector(session)
    stop, thread, result = _start(  # looped and paced: late subscriptions still see all ids
        VisionSettings(connect=[router_endpoint], source=f"dir:{tmp_path}", camera=1,
                       loop=True, fps=20.0)
    )
    assert wait_until(lambda: {p.robot_id for p, _ in col.poses} == {0, 1, 2, 20}, 20)
    stop.set()
    thread.join(20)
    assert not thread.is_alive()
    assert "skipped unreadable image" in caplog.text
    assert result["stats"].frames >= 3 and result["stats"].bad_frames >= 1  # type: ignore
    assert {p.robot_id for p, _ in col.poses} == {0, 1, 2, 20}


def test_dir_source_ends_by_itself(router_endpoint: str, tmp_path: Path) -> None:
    rend = Renderer(CameraModel.virtual(640, 480), RenderParams())
    cv2.imwrite(str(tmp_path / "a.png"), rend.render([], [], None, np.random.default_rng(0)))
    stats = main(VisionSettings(connect=[router_endpoint], source=f"dir:{tmp_path}"),
                 duration_s=30)
    assert stats.frames == 1 and stats.poses == 0


def test_two_cameras_side_by_side(router_endpoint: str, session) -> None:
    runs = [_start(VisionSettings(connect=[router_endpoint], camera=c)) for c in (0, 1)]
    col = Collector(session)
    for c in (0, 1):
        assert bus.wait_alive(session, keys.alive("vision", str(c)), 10)
    rend = Renderer(CameraModel.virtual(640, 480), RenderParams())
    rng = np.random.default_rng(0)
    # the 640x480 whole-field view is too coarse for colour markers: expect no poses (and no
    # wrong ones); a 1280x1024 frame per camera then gives each camera's poses
    _put_frame(session, rend.render([[0, 0, 0]], [7], None, rng), 0, 0, time.time())
    big = Renderer(CameraModel.virtual(W, H), RenderParams())
    imgs = {c: big.render([[0.5 * c, 0, 0]], [10 + c], None, rng) for c in (0, 1)}

    def seen() -> set[tuple[int, int]]:
        with col.lock:
            return {(p.camera, p.robot_id) for p, _ in col.poses}

    for c in (0, 1):
        assert _put_until(lambda c=c: (c, 10 + c) in seen(),
                          lambda c=c: _put_frame(session, imgs[c], c, 1, time.time()))
    assert seen() == {(0, 10), (1, 11)}
    for stop, thread, _ in runs:
        stop.set()
        thread.join(20)


def test_ssl_pattern_and_unidentified_robots_over_zenoh(router_endpoint: str, session) -> None:
    """`--pattern ssl2010`: ids read from the SSL pattern; a robot whose spots are covered is
    published on soccer/vision/{camera}/unidentified with its team and no id (issue 16.3)."""
    from soccer.kernel.messages import UnidentifiedRobots
    from soccer.vision import marker

    cam = 5
    stop, thread, result = _start(
        VisionSettings(connect=[router_endpoint], camera=cam, source="zenoh", pattern="ssl2010"))
    got: list[UnidentifiedRobots] = []
    sub = bus.subscribe(session, keys.unidentified(cam), UnidentifiedRobots,
                        lambda _k, m: got.append(m))
    col = Collector(session)
    model = CameraModel.virtual(W, H)
    rend = Renderer(model, RenderParams(pattern="ssl2010"))
    img = rend.render([[0.0, 0.5, 0.4], [2.0, 1.5, -1.0]], [5, 27], None,
                      np.random.default_rng(1))
    off = marker.SSL2010.spot_offsets()[0]
    c, s = np.cos(-1.0), np.sin(-1.0)
    spot = model.field_to_pixel([[2.0 + c * off[0] - s * off[1], 1.5 + s * off[0] + c * off[1]]])
    cv2.circle(img, tuple(int(v) for v in spot[0]), 8, marker.BACKGROUND_BGR["plate"], -1)
    try:
        assert _put_until(lambda: bool(got) and 0 in col.frames(),
                          lambda: _put_frame(session, img, cam, 0, time.time()))
    finally:
        stop.set()
        thread.join(20)
        sub.undeclare()
    assert {p.robot_id for p, _ in col.poses} == {5}
    msg = got[0]
    assert msg.camera == cam and msg.frame == 0 and len(msg.robots) == 1
    r = msg.robots[0]
    assert r.team == "yellow" and np.hypot(r.x - 2.0, r.y - 1.5) < 0.01


def test_bad_pattern_is_a_config_error(tmp_path) -> None:
    (tmp_path / "p.json").write_text('{"name": "x"}')
    for spec in ("nosuch", str(tmp_path / "p.json")):
        with pytest.raises(ConfigError) as err:
            main(VisionSettings(pattern=spec), duration_s=0.1)
        assert "pattern" in err.value.message
