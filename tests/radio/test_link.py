"""The pure host end (RadioCore) against the pure robot end (FirmwareBank), no sockets."""

from __future__ import annotations

import math

import numpy as np

from soccer.kernel.messages import Cmd
from soccer.radio import codec
from soccer.radio.faults import FaultConfig, FaultInjector
from soccer.radio.link import RadioCore
from soccer.simbot.firmware import FirmwareBank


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
