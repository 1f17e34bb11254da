"""The pure host end (RadioCore) against the pure robot end (FirmwareBank), no sockets."""

from __future__ import annotations

import math

import numpy as np

from soccer.kernel.messages import Cmd
from soccer.radio import codec
from soccer.radio.faults import FaultConfig, FaultInjector
from soccer.radio.link import RadioCore
from soccer.simbot.firmware import FirmwareBank, FirmwareParams


def mk(rid: int, seq: int, wl: float, wr: float, stop: bool = False) -> Cmd:
    return Cmd(robot_id=rid, seq=seq, omega_left=wl, omega_right=wr, v=0.0, omega=0.0,
               t_issue=1.0, t_capture=None, stop=stop)


def test_22_robots_fit_in_4_packets_and_all_apply() -> None:
    ids = list(range(22))
    core, bank = RadioCore(ids), FirmwareBank(ids)
    latest = {i: (mk(i, 100 + i, i, -i), 0.0) for i in ids}
    pkts = core.tick(0.0, latest)
    assert len(pkts) == math.ceil(22 / codec.MAX_ENTRIES_PLAIN) == 4
    assert all(len(p) <= 32 for p in pkts)
    for p in pkts:
        bank.on_packet(p, 0.0)
    assert np.allclose(bank.setpoints(0.0), [[i, -i] for i in ids])
    # with a key: 4 per packet
    keyed = RadioCore(ids, key=b"x" * 16)
    assert len(keyed.tick(0.0, latest)) == 6


def test_stale_commands_become_stop_and_estop_all() -> None:
    core, bank = RadioCore([0, 1], stale_s=0.2), FirmwareBank([0, 1])
    latest = {0: (mk(0, 1, 30.0, 30.0), 0.0), 1: (mk(1, 1, 30.0, 30.0), 0.25)}
    for p in core.tick(0.3, latest):  # robot 0's cmd is 0.3 s old: stale
        bank.on_packet(p, 0.3)
    sp = bank.setpoints(0.3)
    assert np.allclose(sp[0], 0.0) and np.allclose(sp[1], 30.0)
    assert bank.robots[0].status() & codec.STATUS_STOP
    (p,) = core.tick(0.31, latest, estop=True)
    dec = codec.decode(p)
    assert isinstance(dec, codec.CommandPacket) and dec.estop_all
    bank.on_packet(p, 0.31)
    assert np.allclose(bank.setpoints(0.31), 0.0)


def test_feedback_maps_to_cmd_seq_and_stats_count() -> None:
    core, bank = RadioCore([3], ack_timeout_s=0.1), FirmwareBank([3])
    inj = FaultInjector(FaultConfig(loss=0.3, corrupt=0.1, duplicate=0.1), seed=4)
    up = FaultInjector(FaultConfig(loss=0.3, corrupt=0.1), seed=5)
    fbs = []
    for k in range(600):
        t = k / 60
        for p in core.tick(t, {3: (mk(3, 1000 + k, 5.0, 5.0), t)}):
            for _, q in inj.apply(p, t):
                for i in bank.on_packet(q, t):
                    for _, r in up.apply(bank.robots[i].feedback(np.zeros(2)), t):
                        fb = core.on_packet(r, t, 100.0 + t)
                        if fb is not None:
                            fbs.append(fb)
    core.tick(100.0, {})  # expire everything pending
    st = core.stats(0.0).robots[0]
    assert st.sent == 600
    assert st.acked == len(fbs) and st.acked + st.lost == st.sent
    assert {f.last_seq for f in fbs} <= set(range(1000, 1600))
    assert core.corrupt == up.counts.corrupted
    # the robot counted every corrupted copy; the host knows it as of the last feedback
    assert bank.robots[0].rx_bad == inj.counts.corrupted
    assert inj.counts.corrupted - 3 <= st.corrupt <= inj.counts.corrupted
    assert 0.3 < st.acked / st.sent < 0.6
    assert 0.0 <= fbs[-1].link_quality <= 1.0


KEY = bytes.fromhex("000102030405060708090a0b0c0d0e0f")


def _run(core: RadioCore, bank: FirmwareBank, t0: float, n: int,
         wire: list[bytes]) -> list:  # noqa: ANN001
    """n ticks of commands for robot 1; feedback bytes appended to `wire`; published fbs."""
    fbs = []
    for k in range(n):
        t = t0 + k / 60
        for p in core.tick(t, {1: (mk(1, 5000 + k, 5.0, -5.0), t)}):
            for i in bank.on_packet(p, t):
                r = bank.robots[i].feedback(np.array([5.0, -5.0]))
                wire.append(r)
                fb = core.on_packet(r, t, 1000.0 + t)
                if fb is not None:
                    fbs.append(fb)
    return fbs


def test_rebooted_robot_is_followed_on_an_authenticated_link() -> None:
    # issue 14 item 10: a robot counting from 1 again after a reboot was ignored for good
    params = FirmwareParams(key=KEY)
    core = RadioCore([1], key=KEY, first_seq=0xFFFFFFF0)  # the host's counter wraps too
    before: list[bytes] = []
    assert len(_run(core, FirmwareBank([1], params), 0.0, 60, before)) == 60
    assert codec.decode(before[0], KEY).seq == 1  # type: ignore[union-attr]
    # power cycle after 1.1 s of silence: a fresh firmware, counter from 1, nothing kept
    after: list[bytes] = []
    fbs = _run(core, FirmwareBank([1], params), 2.1, 60, after)
    assert codec.decode(after[0], KEY).seq == 1  # type: ignore[union-attr]
    assert len(fbs) == 60 and fbs[-1].last_seq == 5059  # every report published
    assert core.feedback_resyncs == 1
    # replays of feedback recorded before (and after) the reboot are all rejected
    replays = core.replays
    for r in before + after:
        assert core.on_packet(r, 5.0, 1005.0) is None
    assert core.replays - replays == len(before) + len(after)
    st = core.robots[1].fb_window.rejected
    assert st.get("stale", 0) + st.get("duplicate", 0) == len(before) + len(after)


def test_a_restarted_host_rejects_feedback_of_its_earlier_run() -> None:
    params = FirmwareParams(key=KEY)
    old = RadioCore([1], key=KEY, first_seq=1_000_000)
    recorded: list[bytes] = []
    bank = FirmwareBank([1], params)
    _run(old, bank, 0.0, 30, recorded)
    new = RadioCore([1], key=KEY, first_seq=2_000_000)  # wall-clock ms later
    for r in recorded:  # replayed to the new run before the robot hears from it
        assert new.on_packet(r, 0.0, 0.0) is None
    assert new.robots[1].fb_window.rejected == {"unsent": len(recorded)}
    live: list[bytes] = []
    assert len(_run(new, bank, 1.0, 30, live)) == 30  # the same robot, not rebooted


def test_plain_link_still_resyncs_after_a_second_of_silence() -> None:
    core = RadioCore([1])
    wire: list[bytes] = []
    assert len(_run(core, FirmwareBank([1]), 0.0, 30, wire)) == 30
    assert len(_run(core, FirmwareBank([1]), 2.0, 30, wire)) == 30
