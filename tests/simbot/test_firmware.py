"""Robot-end firmware: seq tracking, watchdog ramp, e-stop, feedback, battery."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from soccer.radio import codec
from soccer.simbot.firmware import FirmwareBank, FirmwareParams, RobotFirmware


def cmd(seq: int, rid: int, wl: float, wr: float, **kw: bool) -> bytes:
    return codec.encode_command(codec.CommandPacket(seq, (codec.WheelEntry(rid, wl, wr, **kw),)))


def test_applies_own_entry_only_and_rejects_duplicates_and_old() -> None:
    bank = FirmwareBank([0, 1])
    assert bank.on_packet(cmd(10, 1, 5.0, 6.0), 0.0) == [1]
    assert np.allclose(bank.setpoints(0.0), [[0, 0], [5, 6]])
    assert bank.on_packet(cmd(10, 1, 9.0, 9.0), 0.01) == []  # duplicate seq
    assert bank.on_packet(cmd(9, 1, 9.0, 9.0), 0.01) == []  # older
    assert np.allclose(bank.setpoints(0.02)[1], [5, 6])
    assert bank.robots[1].last_seq == 10
    assert bank.robots[1].seq.duplicates == 1 and bank.robots[1].seq.stale == 1


def test_corrupt_counted_never_applied() -> None:
    bank = FirmwareBank([3])
    good = cmd(1, 3, 50.0, 50.0)
    bad = bytearray(good)
    bad[5] ^= 0x10
    assert bank.on_packet(bytes(bad), 0.0) == []
    assert bank.robots[0].rx_bad == 1 and bank.malformed == {"crc": 1}
    assert np.allclose(bank.setpoints(0.0), 0.0)


@given(st.floats(0.02, 0.5), st.floats(-100, 100), st.floats(-100, 100))
def test_watchdog_ramps_to_zero_after_timeout(timeout: float, wl: float, wr: float) -> None:
    p = FirmwareParams(watchdog_s=timeout, ramp_rad_s2=150.0)
    fw = RobotFirmware(0, p)
    fw.on_decoded(codec.decode(cmd(1, 0, wl, wr)), 0.0)
    dt = 0.005
    t = 0.0
    while t < timeout - 1e-9:
        assert np.allclose(fw.update(t), [codec.quantise(wl), codec.quantise(wr)])
        t += dt
    # from the first update after the timeout, the setpoint falls at the ramp rate
    t_prev = timeout + 1e-6
    prev = np.abs(fw.update(t_prev))
    t = t_prev
    for _ in range(200):
        t += dt
        sp = np.abs(fw.update(t))
        assert np.all(sp <= prev + 1e-12) and np.all(prev - sp <= 150.0 * (t - t_prev) + 1e-9)
        prev, t_prev = sp, t
    t_zero = timeout + max(abs(wl), abs(wr)) / 150.0 + 2 * dt
    assert np.allclose(fw.update(max(t, t_zero)), 0.0)
    assert fw.status() & codec.STATUS_WATCHDOG


def test_watchdog_resyncs_seq_on_plain_links() -> None:
    fw = RobotFirmware(0)
    fw.on_decoded(codec.decode(cmd(20000, 0, 1.0, 1.0)), 0.0)
    assert not fw.on_decoded(codec.decode(cmd(5, 0, 2.0, 2.0)), 0.05)  # "older": rejected
    fw.update(0.2)  # watchdog fires: host may have restarted
    assert fw.on_decoded(codec.decode(cmd(5, 0, 2.0, 2.0)), 0.2)


def test_estop_all_and_entry_estop_stop_immediately() -> None:
    bank = FirmwareBank([0, 1])
    bank.on_packet(codec.encode_command(codec.CommandPacket(1, (
        codec.WheelEntry(0, 30.0, 30.0), codec.WheelEntry(1, 30.0, 30.0)))), 0.0)
    assert np.allclose(bank.setpoints(0.0), 30.0)
    bank.on_packet(codec.encode_command(codec.CommandPacket(2, (), estop_all=True)), 0.01)
    assert np.allclose(bank.setpoints(0.01), 0.0)
    assert all(r.status() & codec.STATUS_ESTOP for r in bank.robots)
    bank.on_packet(cmd(3, 0, 10.0, 10.0), 0.02)  # a normal command clears robot 0's e-stop
    sp = bank.setpoints(0.02)
    assert np.allclose(sp[0], 10.0) and np.allclose(sp[1], 0.0)
    bank.on_packet(cmd(4, 0, 10.0, 10.0, estop=True), 0.03)
    assert np.allclose(bank.setpoints(0.03), 0.0)


def test_feedback_packet_contents() -> None:
    fw = RobotFirmware(7)
    fw.on_decoded(codec.decode(cmd(0x1234, 7, 3.0, 4.0)), 0.0)
    fw.battery.step(np.array([3.0, 4.0]), 1.0)
    fb = codec.decode(fw.feedback(np.array([2.5, 3.5])))
    assert isinstance(fb, codec.FeedbackPacket)
    assert (fb.robot_id, fb.last_seq, fb.omega_left, fb.omega_right) == (7, 0x1234, 2.5, 3.5)
    assert 7.0 < fb.battery_v < 8.4
    assert fb.status == 0


def test_battery_drains_more_under_load() -> None:
    p = FirmwareParams()
    fw_idle, fw_busy = RobotFirmware(0, p), RobotFirmware(1, p)
    for _ in range(600):
        fw_idle.battery.step(np.zeros(2), 1.0)
        fw_busy.battery.step(np.array([80.0, 80.0]), 1.0)
    assert fw_busy.battery.soc < fw_idle.battery.soc < 1.0
    assert fw_busy.battery.voltage < fw_idle.battery.voltage


def test_stop_ramps_at_the_deceleration_limit_estop_is_immediate() -> None:
    # issue 14 item 12: STOP's deceleration is the watchdog's ramp (150 rad/s^2)
    fw = RobotFirmware(0, FirmwareParams(ramp_rad_s2=150.0, watchdog_s=10.0))
    fw.on_decoded(codec.decode(cmd(1, 0, 60.0, -60.0)), 0.0)
    assert np.allclose(fw.update(0.0), [60.0, -60.0])
    fw.on_decoded(codec.decode(cmd(2, 0, 99.0, 99.0, stop=True)), 0.0)  # speeds ignored
    assert np.allclose(fw.update(0.1), [45.0, -45.0])  # 150 rad/s^2 * 0.1 s
    assert np.allclose(fw.update(0.3), [15.0, -15.0])
    assert np.allclose(fw.update(0.5), 0.0) and not fw.watchdog
    assert fw.status() & codec.STATUS_STOP
    fw.on_decoded(codec.decode(cmd(3, 0, 60.0, 60.0)), 0.6)
    fw.on_decoded(codec.decode(cmd(4, 0, 60.0, 60.0, estop=True)), 0.6)
    assert np.allclose(fw.update(0.6), 0.0)  # no ramp


def test_estop_all_without_an_entry_does_not_feed_the_watchdog() -> None:
    bank = FirmwareBank([0], FirmwareParams(watchdog_s=0.1))
    assert bank.on_packet(cmd(1, 0, 10.0, 10.0), 0.0) == [0]
    for k in range(1, 20):  # ESTOP_ALL-only packets every 10 ms: not answered
        t = 0.01 * k
        only = codec.encode_command(codec.CommandPacket(1 + k, (), estop_all=True))
        assert bank.on_packet(only, t) == []
        bank.setpoints(t)
    fw = bank.robots[0]
    assert fw.status() & codec.STATUS_ESTOP and fw.status() & codec.STATUS_WATCHDOG
    assert np.allclose(bank.setpoints(0.2), 0.0)


def test_feedback_counter_starts_at_1_and_acks_the_full_seq_when_authenticated() -> None:
    key = bytes(range(16))
    fw = RobotFirmware(2, FirmwareParams(key=key))
    pkt = codec.encode_command(codec.CommandPacket(0xABCD1234, (codec.WheelEntry(2, 1, 1),)),
                               key)
    assert fw.on_decoded(codec.decode(pkt, key), 0.0)
    fb = codec.decode(fw.feedback(np.zeros(2)), key)
    assert isinstance(fb, codec.FeedbackPacket)
    assert fb.seq == 1 and fb.last_seq == 0xABCD1234  # all 32 bits: the host's proof
    plain = RobotFirmware(2)
    plain.on_decoded(codec.decode(cmd(0x1234, 2, 1.0, 1.0)), 0.0)
    assert codec.decode(plain.feedback(np.zeros(2))).seq == 1  # type: ignore[union-attr]
