"""Codec properties (hypothesis): round trip, bit-error detection, fuzzing, auth and replay."""

from __future__ import annotations

import itertools
from decimal import ROUND_HALF_UP, Decimal

import numpy as np
import pytest
from crc import Calculator, Crc32
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.radio import codec
from soccer.radio.seq import SeqTracker, seq_diff, seq_newer

KEY = b"k" * 16
speeds = st.floats(-codec.WHEEL_MAX, codec.WHEEL_MAX, allow_nan=False)


@st.composite
def entries(draw: st.DrawFn, max_n: int = codec.MAX_ENTRIES_PLAIN) -> tuple[codec.WheelEntry, ...]:
    ids = draw(st.lists(st.integers(0, 31), max_size=max_n, unique=True))
    return tuple(
        codec.WheelEntry(i, codec.quantise(draw(speeds)), codec.quantise(draw(speeds)),
                         draw(st.booleans()), draw(st.booleans()))
        for i in ids
    )


def stops_zeroed(es: tuple[codec.WheelEntry, ...]) -> tuple[codec.WheelEntry, ...]:
    """What the receiver sees: a STOP / ESTOP entry's wheel fields are sent as 0."""
    return tuple(codec.WheelEntry(e.robot_id, 0.0, 0.0, e.stop, e.estop) if e.stop or e.estop
                 else e for e in es)


@given(entries(), st.integers(0, 0xFFFF), st.booleans())
def test_command_round_trip(es: tuple[codec.WheelEntry, ...], seq: int, estop: bool) -> None:
    pkt = codec.CommandPacket(seq, es, estop)
    data = codec.encode_command(pkt)
    assert len(data) <= codec.MAX_PACKET
    assert codec.decode(data) == codec.CommandPacket(seq, stops_zeroed(es), estop)


@given(entries(codec.MAX_ENTRIES_AUTH), st.integers(0, 0xFFFFFFFF))
def test_command_round_trip_auth(es: tuple[codec.WheelEntry, ...], seq: int) -> None:
    pkt = codec.CommandPacket(seq, es)
    data = codec.encode_command(pkt, KEY)
    assert len(data) <= codec.MAX_PACKET
    assert codec.decode(data, KEY) == codec.CommandPacket(seq, stops_zeroed(es))
    assert codec.decode(data) == codec.Malformed("auth")
    assert codec.decode(data, b"other key") == codec.Malformed("mac")


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_wheel_quantisation_saturates(w: float) -> None:
    c = codec.wheel_to_counts(w)
    assert -codec.WHEEL_COUNTS <= c <= codec.WHEEL_COUNTS
    if abs(w) <= codec.WHEEL_MAX:
        assert abs(c * codec.WHEEL_LSB - w) <= codec.WHEEL_LSB / 2 + 1e-9


@given(
    st.integers(0, 0xFFFF), st.integers(0, 31), st.integers(0, 15), st.integers(0, 0xFFFF),
    speeds, speeds, st.floats(0, 65.535), st.integers(0, 0xFFFF),
)
def test_feedback_round_trip(seq, rid, status, last, wl, wr, volts, bad) -> None:  # noqa: ANN001
    pkt = codec.FeedbackPacket(seq, rid, status, last, codec.quantise_feedback(wl),
                               codec.quantise_feedback(wr),
                               round(volts * 1000) / 1000, bad)
    got = codec.decode(codec.encode_feedback(pkt))
    assert got == pkt


def test_too_many_entries_rejected_on_encode() -> None:
    es = tuple(codec.WheelEntry(i, 0, 0) for i in range(7))
    try:
        codec.encode_command(codec.CommandPacket(0, es))
    except ValueError as exc:
        assert "at most 6" in str(exc)
    else:
        raise AssertionError("seven entries must not encode")


def _all_bit_errors(data: bytes, k: int) -> int:
    n = len(data) * 8
    checked = 0
    for bits in itertools.combinations(range(n), k):
        buf = bytearray(data)
        for b in bits:
            buf[b // 8] ^= 1 << (b % 8)
        assert isinstance(codec.decode(bytes(buf)), codec.Malformed), bits
        checked += 1
    return checked


def test_every_1_and_2_bit_error_detected_exhaustively() -> None:
    es = tuple(codec.WheelEntry(i, 12.3 * i, -4.5 * i) for i in range(6))
    data = codec.encode_command(codec.CommandPacket(0xBEEF, es))  # 32 bytes, 256 bits
    assert _all_bit_errors(data, 1) == 256
    assert _all_bit_errors(data, 2) == 256 * 255 // 2


def test_every_3_bit_error_detected_crc_exhaustive() -> None:
    """All C(256,3) = 2,763,520 three-bit patterns over a full 32-byte frame leave a nonzero
    CRC-32/ISO-HDLC syndrome. CRC is linear, so the syndrome of an error pattern does not
    depend on the data: XOR of the per-bit syndromes must be nonzero for every triple."""
    n = 32 * 8
    zero = bytes(32)
    base = codec.crc32(zero[:28]) ^ int.from_bytes(zero[28:], "little")
    synd = np.zeros(n, np.int64)
    for b in range(n):
        buf = bytearray(zero)
        buf[b // 8] ^= 1 << (b % 8)
        synd[b] = codec.crc32(bytes(buf[:28])) ^ int.from_bytes(buf[28:], "little") ^ base
    assert (synd != 0).all()
    pair = synd[:, None] ^ synd[None, :]
    iu = np.triu_indices(n, 1)
    assert (pair[iu] != 0).all()
    bad = 0
    for k in range(n):
        # triples (i, j, k) with i < j < k: pair syndrome equal to synd[k] -> undetected
        i, j = iu
        sel = j < k
        bad += int(np.count_nonzero(pair[i[sel], j[sel]] == synd[k]))
    assert bad == 0


@settings(max_examples=300)
@given(entries(), st.integers(0, 0xFFFF), st.data())
def test_three_bit_errors_detected_by_decoder(
    es: tuple[codec.WheelEntry, ...], seq: int, data: st.DataObject
) -> None:
    pkt = codec.encode_command(codec.CommandPacket(seq, es))
    n = len(pkt) * 8
    bits = data.draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=3, unique=True))
    buf = bytearray(pkt)
    for b in bits:
        buf[b // 8] ^= 1 << (b % 8)
    assert isinstance(codec.decode(bytes(buf)), codec.Malformed)


@given(st.binary(max_size=300))
def test_decoder_total_on_random_bytes(data: bytes) -> None:
    out = codec.decode(data)
    assert isinstance(out, codec.Malformed | codec.CommandPacket | codec.FeedbackPacket)
    out = codec.decode(data, KEY)
    assert isinstance(out, codec.Malformed | codec.CommandPacket | codec.FeedbackPacket)


def test_fuzz_bounded_sample_never_applies_unsent() -> None:
    """A bounded slice of the million-packet fuzz of `soccer-host bench radio`."""
    from soccer.tools.bench.radio import fuzz_decoder

    res = fuzz_decoder(20_000, seed=3)
    assert res["crashes"] == 0
    assert res["unsent_applied"] == 0
    assert res["packets"] == 20_000
    assert res["malformed"] > 0 and res["valid_sent"] > 0


def test_crc_matches_crc_package_on_random_data() -> None:
    calc = Calculator(Crc32.CRC32)
    rng = np.random.default_rng(0)
    for _ in range(200):
        d = rng.integers(0, 256, int(rng.integers(0, 40)), dtype=np.uint8).tobytes()
        assert codec.crc32(d) == calc.checksum(d)


@given(st.integers(0, 0xFFFF), st.integers(1, 0x7FFF))
def test_seq_wraparound(a: int, d: int) -> None:
    b = (a + d) & 0xFFFF
    assert seq_newer(b, a) and not seq_newer(a, b)
    assert seq_diff(b, a) == d
    t = SeqTracker()
    assert t.accept(a) and t.accept(b)
    assert not t.accept(b) and t.duplicates == 1
    assert not t.accept(a) and t.stale == 1


def test_seq_wrap_65535_to_0() -> None:
    t = SeqTracker()
    assert t.accept(65534) and t.accept(65535) and t.accept(0) and t.accept(1)
    assert not t.accept(65535)


def test_auth_wrong_mac_and_replay_rejected_then_next_accepted() -> None:
    from soccer.simbot.firmware import FirmwareParams, RobotFirmware

    fw = RobotFirmware(2, FirmwareParams(key=KEY))

    def cmd(seq: int, w: float, key: bytes = KEY) -> bytes:
        return codec.encode_command(codec.CommandPacket(seq, (codec.WheelEntry(2, w, w),)), key)

    assert fw.on_decoded(codec.decode(cmd(1000, 5.0), KEY), 0.0)
    assert fw.last_seq == 1000
    forged = cmd(1001, 50.0, key=b"attacker")
    assert not fw.on_decoded(codec.decode(forged, KEY), 0.01)
    tampered = bytearray(cmd(1001, 50.0))
    tampered[7] ^= 0x01  # change the wheel speed and fix up the CRC: the MAC still fails
    tampered[-4:] = codec.crc32(bytes(tampered[:-4])).to_bytes(4, "little")
    assert codec.decode(bytes(tampered), KEY) == codec.Malformed("mac")
    assert not fw.on_decoded(codec.decode(bytes(tampered), KEY), 0.01)
    replay = cmd(1000, 5.0)
    assert not fw.on_decoded(codec.decode(replay, KEY), 0.02)
    # even after the watchdog fired, an authenticated robot does not resync to a replay
    fw.update(0.5)
    assert fw.watchdog
    assert not fw.on_decoded(codec.decode(replay, KEY), 0.5)
    assert fw.on_decoded(codec.decode(cmd(1002, 7.0), KEY), 0.51)
    assert np.allclose(fw.target, [7.0, 7.0])
    assert fw.rx_bad == 2


@given(st.integers(0, 31), speeds, speeds, st.sampled_from([(True, False), (False, True),
                                                             (True, True)]))
def test_stop_and_estop_entries_carry_zero_wheels(rid, wl, wr, flags) -> None:  # noqa: ANN001
    # issue 14 item 11: the caller's speeds used to go on the wire with STOP / ESTOP
    stop, estop = flags
    data = codec.encode_command(codec.CommandPacket(1, (codec.WheelEntry(rid, wl, wr, stop,
                                                                         estop),)))
    assert data[5:8] == b"\x00\x00\x00"  # the 24-bit wheel word of the only entry
    for key in (None, KEY):
        pkt = codec.decode(codec.encode_command(
            codec.CommandPacket(7, (codec.WheelEntry(rid, wl, wr, stop, estop),)), key), key)
        assert isinstance(pkt, codec.CommandPacket)
        assert (pkt.entries[0].omega_left, pkt.entries[0].omega_right) == (0.0, 0.0)


def test_nonzero_wheel_fields_of_a_stop_entry_are_ignored_on_receipt() -> None:
    # a sender that does not zero them (an older host): the packet is valid, fields unused
    body = bytes([5 | codec.ENTRY_STOP, 0xC8, 0x80, 0xF3])  # robot 5, STOP, left 10 right -10
    raw = bytes([0x11, 1, 3, 0]) + body
    raw += codec.crc32(raw).to_bytes(4, "little")
    pkt = codec.decode(raw)
    assert pkt == codec.CommandPacket(3, (codec.WheelEntry(5, 0.0, 0.0, stop=True),))


def test_ties_round_away_from_zero() -> None:
    # issue 14 item 12: the doc says how ties round (C lround of the IEEE double quotient)
    assert [codec.wheel_to_counts(w) for w in (0.025, -0.025, 0.125, -0.125)] == [1, -1, 3, -3]
    assert [codec.fb_wheel_to_counts(w) for w in (0.005, -0.005, 0.025)] == [1, -1, 3]
    # Python's round() would give 0, 0, 2, -2 (half to even) for the first four


@given(st.floats(-codec.WHEEL_MAX, codec.WHEEL_MAX, allow_nan=False))
def test_rounding_is_lround_of_the_double_quotient(w: float) -> None:
    def lround(q: float) -> int:  # C lround: the exact double, ties away from zero
        return int(Decimal(q).quantize(Decimal(1), rounding=ROUND_HALF_UP))

    assert codec.wheel_to_counts(w) == max(-2047, min(2047, lround(w / codec.WHEEL_LSB)))
    assert codec.fb_wheel_to_counts(w) == lround(w / codec.FB_WHEEL_LSB)


@pytest.mark.parametrize("bad, why", [("00" * 15, "16..64 bytes"), ("00" * 65, "16..64 bytes"),
                                      ("zz", "hex")])
def test_keys_of_the_wrong_length_are_refused(bad: str, why: str) -> None:
    assert codec.parse_key("00" * 16) == bytes(16)
    with pytest.raises(ValueError, match=why):
        codec.parse_key(bad)


def test_mac_check_is_constant_time(monkeypatch: pytest.MonkeyPatch) -> None:
    # issue 14 item 12: the MAC comparison goes through hmac.compare_digest
    calls = []
    real = codec.hmac.compare_digest

    def spy(a: bytes, b: bytes) -> bool:
        calls.append((a, b))
        return real(a, b)

    monkeypatch.setattr(codec.hmac, "compare_digest", spy)
    key = bytes(16)
    data = codec.encode_command(codec.CommandPacket(5, (codec.WheelEntry(1, 1.0, 1.0),)), key)
    assert isinstance(codec.decode(data, key), codec.CommandPacket)
    assert len(calls) == 1 and calls[0][1] == data[-8:-4]
