"""MCAP record/replay: real router, real sessions, real files read back with `mcap`."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import (
    Cmd,
    CmdBatch,
    Command,
    DetectedRobot,
    DetectionFrame,
    FrameHeader,
    Pose,
    Pose2D,
    Telemetry,
    Truth,
    TruthRobot,
    decode,
)
from soccer.tools import record, replay
from tests.conftest import wait_until

BLOCK = zenoh.CongestionControl.BLOCK


class _Seen:
    """A subscriber callback that counts samples; set once `n` have arrived."""

    def __init__(self, n: int) -> None:
        self.n, self.count, self._done = n, 0, threading.Event()

    def __call__(self, _sample: object) -> None:
        self.count += 1
        if self.count >= self.n:
            self._done.set()

    def is_set(self) -> bool:
        return self._done.is_set()


def _pose(i: int, k: int, t: float) -> Pose:
    return Pose(
        robot_id=i, x=0.1 * k, y=0.0, theta=0.0, t_capture=t - 0.15, t_sent=t,
        camera=0, frame=k, confidence=1.0,
    )


def _frame(k: int, t: float) -> DetectionFrame:
    return DetectionFrame(
        camera=0, frame=k, t_capture=t - 0.15, t_sent=t,
        robots=[DetectedRobot(robot_id=i, x=0.1 * k, y=0.0, theta=0.0, confidence=1.0)
                for i in range(3)],
    )


def _cmd(i: int, k: int, t: float) -> Cmd:
    return Cmd(
        robot_id=i, seq=k, omega_left=1.0, omega_right=2.0, v=0.03, omega=0.3,
        t_issue=t, t_capture=t - 0.15,
    )


def _tel(i: int, t: float) -> Telemetry:
    return Telemetry(
        robot_id=i, t=t, state="tracking", controller="pfc-delay",
        reference=Pose2D(x=1.0, y=0.0, theta=0.0),
        command=Command(v=0.0, omega=0.0, omega_left=0.0, omega_right=0.0),
    )


def test_message_type_by_key() -> None:
    assert record.message_type("soccer/robot/3/pose") is Pose
    assert record.message_type("soccer/robot/3/telemetry") is Telemetry
    assert record.message_type("soccer/sim/truth") is Truth
    assert record.message_type("soccer/vision/2/detections") is DetectionFrame
    assert record.message_type("soccer/control/a-1/cmds") is CmdBatch
    assert record.message_type("soccer/robot/3/unknown") is None
    assert record.message_type("soccer/other") is None
    assert record.is_frame_key("soccer/vision/0/frame")
    assert not record.is_frame_key("soccer/robot/0/pose")


def test_record_keys_cover_every_topic_and_only_topics_that_exist() -> None:
    from soccer.tools.bench.floor import PING, PONG

    topics = [
        keys.BALL, keys.ESTOP, keys.TRUTH, keys.RADIO_STATS, keys.pose(3), keys.goal(3),
        keys.cmd(3), keys.telemetry(3), keys.feedback(3), PING.format(0), PONG.format(0),
        keys.detections(0), keys.cmd_batch("a"), keys.unidentified(0),
    ]
    exprs = [zenoh.KeyExpr(k) for k in record.RECORD_KEYS]
    uncovered = [t for t in topics if not any(e.intersects(zenoh.KeyExpr(t)) for e in exprs)]
    assert not uncovered
    unused = [k for k, e in zip(record.RECORD_KEYS, exprs, strict=True)
              if not any(e.intersects(zenoh.KeyExpr(t)) for t in topics)]
    assert not unused, f"RECORD_KEYS entries no topic uses: {unused}"
    frame = zenoh.KeyExpr(keys.frame(0))
    assert not any(e.intersects(frame) for e in exprs)


def test_publish_time_is_the_senders_stamp() -> None:
    t = 1_700_000_000.25
    assert record.publish_time_ns(Cmd, bus.encode(_cmd(0, 1, t)), 5) == int(t * 1e9)
    assert record.publish_time_ns(Pose, bus.encode(_pose(0, 1, t)), 5) == int(t * 1e9)
    assert record.publish_time_ns(None, b"{}", 5) == 5
    assert record.publish_time_ns(Cmd, b"not json", 7) == 7


def test_replay_offsets_keep_gaps_and_scale_by_speed() -> None:
    ns = [10_000_000_000, 10_500_000_000, 12_000_000_000]
    assert replay.replay_offsets_s(ns, 1.0) == [0.0, 0.5, 2.0]
    assert replay.replay_offsets_s(ns, 2.0) == [0.0, 0.25, 1.0]
    with pytest.raises(ValueError):
        replay.replay_offsets_s(ns, 0.0)


@settings(max_examples=30, deadline=None)
@given(
    w=st.integers(1, 12), h=st.integers(1, 9), gray=st.booleans(), seed=st.integers(0, 2**31)
)
def test_raw_image_round_trip(w: int, h: int, gray: bool, seed: int) -> None:
    header = FrameHeader(
        camera=1, frame=seed % 1000, t_capture=1.5e9 + seed / 7, width=w, height=h,
        pixel_format="gray8" if gray else "bgr8",
    )
    pixels = np.random.default_rng(seed).integers(0, 256, header.nbytes, dtype=np.uint8)
    data = record.frame_to_raw_image(header, pixels.tobytes())
    doc = json.loads(data)
    assert doc["width"] == w and doc["height"] == h
    assert doc["step"] == w * (1 if gray else 3)
    hdr, px = record.raw_image_to_frame(data)
    assert FrameHeader.model_validate_json(hdr) == header
    assert px == pixels.tobytes()


def test_record_then_read_back_counts_and_schemas(
    session: zenoh.Session, router_endpoint: str, tmp_path: Path
) -> None:
    path = tmp_path / "run.mcap"
    stop, ready = threading.Event(), threading.Event()
    out: dict[str, record.RecordResult] = {}
    rec_session = bus.open_session([router_endpoint])
    t = threading.Thread(
        target=lambda: out.setdefault(
            "r", record.record(rec_session, path, stop=stop, ready=ready)
        ),
        daemon=True,
    )
    t.start()
    assert ready.wait(10)
    # the token is declared after the subscribers, so once it is seen they are routed
    assert bus.wait_alive(session, "soccer/alive/record/0", timeout_s=10)
    n = 25
    now = time.time()
    for k in range(n):
        for i in range(3):
            # BLOCK: a burst of 225 puts must all arrive, however loaded the machine
            bus.put(session, keys.pose(i), _pose(i, k, now + k), congestion_control=BLOCK)
            bus.put(session, keys.cmd(i), _cmd(i, k, now + k), congestion_control=BLOCK)
            bus.put(session, keys.telemetry(i), _tel(i, now + k), congestion_control=BLOCK)
        bus.put(session, keys.detections(0), _frame(k, now + k), congestion_control=BLOCK)
        cmds = [_cmd(i, k, now + k) for i in range(3)]
        batch = CmdBatch(instance="a", t_issue=now + k, cmds=cmds)
        bus.put(session, keys.cmd_batch("a"), batch, congestion_control=BLOCK)
    session.put("soccer/custom/thing", b"\x00\x01binary")
    session.put(keys.frame(0), b"\x00" * 12, attachment=b"{}")  # frames: off by default
    session.delete(keys.goal(0))  # deletes are not recorded
    # the last samples: the recorder's session dispatches a link's samples in order, to
    # every matching subscriber, so once the probe has the second truth the recorder's
    # callback has run for the first one and for everything before it
    got = _Seen(2)
    probe = rec_session.declare_subscriber(keys.TRUTH, got)
    truth = Truth(t=now, robots=[TruthRobot(robot_id=0, x=0, y=0, theta=0, v=0, omega=0)])
    assert wait_until(lambda: bus.put(session, keys.TRUTH, truth) or got.is_set(), 10, 0.1)
    probe.undeclare()
    stop.set()
    t.join(20)
    rec_session.close()
    assert not t.is_alive()

    counts = record.summary_counts(path)
    for i in range(3):
        assert counts[f"soccer/robot/{i}/pose"] == n
        assert counts[f"soccer/robot/{i}/cmd"] == n
        assert counts[f"soccer/robot/{i}/telemetry"] == n
    assert counts[keys.detections(0)] == n and counts[keys.cmd_batch("a")] == n
    assert counts["soccer/sim/truth"] >= 1
    assert counts["soccer/custom/thing"] == 1
    assert "soccer/vision/0/frame" not in counts
    assert "soccer/robot/0/goal" not in counts
    assert counts == out["r"].counts

    msgs = list(record.read_messages(path))
    by_topic = {m.topic: m for m in msgs}
    assert by_topic["soccer/robot/0/cmd"].schema == "Cmd"
    assert by_topic["soccer/robot/1/telemetry"].schema == "Telemetry"
    assert by_topic[keys.detections(0)].schema == "DetectionFrame"
    assert by_topic[keys.cmd_batch("a")].schema == "CmdBatch"
    assert by_topic[keys.detections(0)].publish_time_ns == int(round((now + n - 1) * 1e9))
    assert by_topic["soccer/custom/thing"].schema == ""
    assert by_topic["soccer/custom/thing"].data == b"\x00\x01binary"
    cmd0 = [m for m in msgs if m.topic == "soccer/robot/0/cmd"]
    assert [decode(Cmd, m.data).seq for m in cmd0] == list(range(n))
    assert cmd0[3].publish_time_ns == int(round((now + 3) * 1e9))
    assert all(abs(m.log_time_ns - time.time_ns()) < 120e9 for m in msgs)
    assert [m.log_time_ns for m in msgs] == sorted(m.log_time_ns for m in msgs)


def _write_file(path: Path, n: int, gap_ns: int) -> float:
    rec = record.McapRecorder(path)
    t0 = time.time_ns()
    for k in range(n):
        rec.write(keys.cmd(1), bus.encode(_cmd(1, k, t0 / 1e9)), t0 + k * gap_ns)
    header = FrameHeader(camera=0, frame=7, t_capture=t0 / 1e9, width=4, height=2)
    rec.write(keys.frame(0), bytes(range(24)), t0 + n * gap_ns, header.model_dump_json().encode())
    rec.close()
    return t0 / 1e9


def test_replay_publishes_with_original_timing(session: zenoh.Session, tmp_path: Path) -> None:
    path = tmp_path / "cmds.mcap"
    n, gap_ns, speed = 20, 50_000_000, 2.0
    _write_file(path, n, gap_ns)
    assert record.summary_counts(path) == {keys.cmd(1): n, keys.frame(0): 1}
    got: list[tuple[float, str, bytes, bytes | None]] = []

    def on(s: zenoh.Sample) -> None:
        att = s.attachment.to_bytes() if s.attachment is not None else None
        got.append((time.monotonic(), str(s.key_expr), s.payload.to_bytes(), att))

    subs = [session.declare_subscriber(k, on) for k in ("soccer/robot/**", keys.frame(0))]
    pub_session = session  # same session: local delivery, no routing delay
    t_start = time.monotonic()
    sent = replay.replay(pub_session, path, speed=speed)
    elapsed = time.monotonic() - t_start
    assert wait_until(lambda: len(got) == n + 1, 10)
    for s in subs:
        s.undeclare()
    assert sent == {keys.cmd(1): n, keys.frame(0): 1}
    seqs = [decode(Cmd, p).seq for _, k, p, _ in got if k == keys.cmd(1)]
    assert seqs == list(range(n))
    # the original span (n gaps, the frame last) divided by speed is a lower bound
    assert elapsed >= n * gap_ns / 1e9 / speed * 0.95
    assert got[-1][0] - got[0][0] >= n * gap_ns / 1e9 / speed * 0.95
    _, key, pixels, att = got[-1]
    assert key == keys.frame(0) and pixels == bytes(range(24))
    assert att is not None and FrameHeader.model_validate_json(att).frame == 7


def test_replay_marks_poses_derived_when_frames_were_recorded(
    session: zenoh.Session, tmp_path: Path
) -> None:
    """MCAP keeps no attachment: replay restores vision's "derived" mark on the per-robot
    poses of a recording with detection frames (control reads each frame once), and leaves
    per-robot cmds alone when no batch was recorded (radio still takes them)."""
    assert replay.derived_topics([keys.detections(0), keys.pose(1), keys.cmd(1)]) == {
        keys.pose(1)
    }
    assert replay.derived_topics([keys.cmd_batch("a"), keys.pose(1), keys.cmd(1)]) == {
        keys.cmd(1)
    }
    path = tmp_path / "frames.mcap"
    rec = record.McapRecorder(path)
    t0 = time.time_ns()
    rec.write(keys.detections(0), bus.encode(_frame(0, t0 / 1e9)), t0)
    rec.write(keys.pose(1), bus.encode(_pose(1, 0, t0 / 1e9)), t0 + 1000)
    rec.write(keys.cmd(1), bus.encode(_cmd(1, 0, t0 / 1e9)), t0 + 2000)
    rec.close()
    got: dict[str, bytes | None] = {}
    sub = session.declare_subscriber("soccer/**", lambda s: got.setdefault(
        str(s.key_expr), s.attachment.to_bytes() if s.attachment is not None else None))
    try:
        replay.replay(session, path)
        assert wait_until(lambda: len(got) == 3, 10)
    finally:
        sub.undeclare()
    assert got == {keys.detections(0): None, keys.pose(1): keys.DERIVED, keys.cmd(1): None}


def test_replay_duration_bounds_the_run(session: zenoh.Session, tmp_path: Path) -> None:
    path = tmp_path / "long.mcap"
    _write_file(path, 40, 100_000_000)  # 4 s of recording
    t_start = time.monotonic()
    sent = replay.replay(session, path, speed=1.0, duration_s=0.5)
    assert time.monotonic() - t_start < 3.0
    assert 1 <= sent[keys.cmd(1)] <= 6
    with pytest.raises(ValueError):
        replay.replay(session, path, speed=1000.0)


def test_record_frames_when_asked(
    session: zenoh.Session, router_endpoint: str, tmp_path: Path
) -> None:
    path = tmp_path / "frames.mcap"
    stop, ready = threading.Event(), threading.Event()
    rec_session = bus.open_session([router_endpoint])
    t = threading.Thread(
        target=record.record, args=(rec_session, path),
        kwargs={"frames": True, "stop": stop, "ready": ready}, daemon=True,
    )
    t.start()
    assert ready.wait(10) and bus.wait_alive(session, "soccer/alive/record/0", timeout_s=10)
    header = FrameHeader(camera=2, frame=3, t_capture=time.time(), width=2, height=2)
    session.put(keys.frame(2), bytes(12), attachment=header.model_dump_json().encode())
    session.put(keys.frame(2), bytes(12), attachment=b"garbage")  # dropped, logged
    got = _Seen(2)
    probe = rec_session.declare_subscriber(keys.ESTOP, got)
    from soccer.kernel.messages import Estop

    assert wait_until(
        lambda: bus.put(session, keys.ESTOP, Estop(active=False)) or got.is_set(), 10, 0.1
    )
    probe.undeclare()
    stop.set()
    t.join(20)
    rec_session.close()
    frames = [m for m in record.read_messages(path) if m.topic == keys.frame(2)]
    assert len(frames) == 1 and frames[0].schema == "foxglove.RawImage"
    assert frames[0].publish_time_ns == int(round(header.t_capture * 1e9))
    hdr, px = record.raw_image_to_frame(frames[0].data)
    assert FrameHeader.model_validate_json(hdr) == header and px == bytes(12)


def test_replay_cli_publishes_the_file(
    session: zenoh.Session, router_endpoint: str, tmp_path: Path
) -> None:
    import subprocess
    import sys

    from tests.conftest import REPO

    path = tmp_path / "cli.mcap"
    _write_file(path, 10, 20_000_000)
    got: list[str] = []
    sub = session.declare_subscriber("soccer/**", lambda s: got.append(str(s.key_expr)))
    out = subprocess.run(
        [sys.executable, "-m", "soccer.tools.cli", "replay", str(path),
         "--connect", router_endpoint,
         "--speed", "2"],
        capture_output=True, text=True, timeout=60, cwd=REPO,
    )
    assert out.returncode == 0, out.stderr
    assert "replayed 11 messages on 2 topics" in out.stdout
    assert wait_until(lambda: len(got) == 11, 10), got
    sub.undeclare()
    bad = subprocess.run(
        [sys.executable, "-m", "soccer.tools.cli", "replay", str(path), "--speed", "1000"],
        capture_output=True, text=True, timeout=60, cwd=REPO,
    )
    assert bad.returncode == 2 and "speed" in bad.stderr.lower()
