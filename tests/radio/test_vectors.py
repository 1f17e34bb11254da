"""The test vectors of docs/radio-protocol.md, checked against the codec."""

from __future__ import annotations

import re

import pytest
from crc import Calculator, Crc32

from soccer.radio import codec
from soccer.radio.framing import StreamDecoder, frame
from soccer.radio.seq import FeedbackWindow
from tests.conftest import REPO

KEY = bytes.fromhex("000102030405060708090a0b0c0d0e0f")

PACKETS = {
    "cmd1": (codec.CommandPacket(1, (codec.WheelEntry(0, 10.0, -10.0),)), None),
    "cmd6": (
        codec.CommandPacket(
            0xFFFF,
            (
                codec.WheelEntry(3, 1.5, 2.25),
                codec.WheelEntry(7, 0.0, 0.0, stop=True),
                codec.WheelEntry(31, -100.0, 100.0),
                codec.WheelEntry(12, 102.35, -102.35),
                codec.WheelEntry(5, 0.0, 0.0, estop=True),
                codec.WheelEntry(9, -0.05, 0.05),
            ),
        ),
        None,
    ),
    "estop": (codec.CommandPacket(42, (), estop_all=True), None),
    "cmdauth": (codec.CommandPacket(0x12345678, (codec.WheelEntry(1, 20.0, 20.0),)), KEY),
    "fb": (codec.FeedbackPacket(9, 4, codec.STATUS_WATCHDOG, 0x0102, 12.34, -5.0, 7.9, 3), None),
    # robot 1 answering cmdauth: its first feedback after boot (counter 1), the full
    # 32-bit seq it acknowledges (the AUTH body's last 2 bytes carry its high half)
    "fbauth": (codec.FeedbackPacket(1, 1, 0, 0x12345678, 20.0, 20.0, 8.1, 0), KEY),
    # the same robot after a reboot: counter 1 again, acknowledging a newer command
    "fbreboot": (codec.FeedbackPacket(1, 1, 0, 0x1234567B, 20.0, 20.0, 8.1, 0), KEY),
}


def doc_vectors() -> dict[str, tuple[bytes, bytes]]:
    text = (REPO / "docs" / "radio-protocol.md").read_text()
    rows = re.findall(r"^\| (\w+) \| [^|]+ \| `([0-9a-f ]+)` \| `([0-9a-f ]+)` \|$", text, re.M)
    return {name: (bytes.fromhex(p), bytes.fromhex(f)) for name, p, f in rows}


def test_doc_lists_every_vector() -> None:
    assert set(doc_vectors()) == set(PACKETS)


@pytest.mark.parametrize("name", sorted(PACKETS))
def test_vector(name: str) -> None:
    pkt, key = PACKETS[name]
    want, want_frame = doc_vectors()[name]
    enc = (codec.encode_command(pkt, key) if isinstance(pkt, codec.CommandPacket)
           else codec.encode_feedback(pkt, key))
    assert enc == want
    assert len(enc) <= codec.MAX_PACKET
    assert codec.decode(want, key) == pkt
    assert frame(want) == want_frame
    assert StreamDecoder().feed(want_frame) == [want]


def test_crc_is_the_catalogue_crc32_iso_hdlc() -> None:
    calc = Calculator(Crc32.CRC32)
    assert codec.crc32(b"123456789") == calc.checksum(b"123456789") == 0xCBF43926
    for name in PACKETS:
        p, _ = doc_vectors()[name]
        assert int.from_bytes(p[-4:], "little") == calc.checksum(p[:-4])


def doc_window_vectors() -> tuple[tuple[int, int], list[tuple[str, int, int, str]]]:
    """The doc's feedback-window table: (first_sent, next_seq) and the steps in order."""
    text = (REPO / "docs" / "radio-protocol.md").read_text()
    (first, nxt), = re.findall(r"first_sent `(0x[0-9a-f]+)`, next_seq `(0x[0-9a-f]+)`", text)
    rows = re.findall(r"^\| (\w) \| [^|]* \| (\d+) \| `(0x[0-9a-f]+)` \| (\w+) \|$", text,
                      re.M)
    return (int(first, 16), int(nxt, 16)), [(n, int(c), int(a, 16), v) for n, c, a, v in rows]


def test_feedback_window_vectors() -> None:
    (first, nxt), steps = doc_window_vectors()
    assert len(steps) >= 8 and {v for *_, v in steps} == {"accept", "duplicate", "stale",
                                                          "unsent"}
    w = FeedbackWindow()
    for name, counter, ack, want in steps:
        got = w.verdict(ack, counter, first, nxt) or "accept"
        assert got == want, name
        w.accept(ack, counter, first, nxt)
    assert w.resyncs == 1
