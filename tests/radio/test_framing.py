"""COBS stream framing: round trip, arbitrary chunking, resynchronisation after garbage."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from soccer.radio import codec
from soccer.radio.framing import StreamDecoder, frame


@given(st.lists(st.binary(min_size=1, max_size=32), max_size=20), st.integers(1, 50))
def test_stream_round_trip_any_chunking(packets: list[bytes], chunk: int) -> None:
    stream = b"".join(frame(p) for p in packets)
    assert all(0 not in frame(p)[:-1] for p in packets)
    dec = StreamDecoder()
    out: list[bytes] = []
    for i in range(0, len(stream), chunk):
        out += dec.feed(stream[i : i + chunk])
    assert out == packets
    assert dec.bad_frames == 0


@given(st.binary(max_size=400), st.lists(st.integers(0, 0xFFFF), min_size=1, max_size=5))
def test_resync_after_garbage(garbage: bytes, seqs: list[int]) -> None:
    pkts = [codec.encode_command(codec.CommandPacket(s, (codec.WheelEntry(1, 1.0, -1.0),)))
            for s in seqs]
    dec = StreamDecoder()
    junk = dec.feed(garbage)  # may yield junk "packets"; the codec rejects or accepts them
    del junk
    out = dec.feed(b"\x00" + b"".join(frame(p) for p in pkts))
    assert out[-len(pkts):] == pkts


def test_overlong_frame_dropped_and_counted() -> None:
    dec = StreamDecoder()
    good = codec.encode_command(codec.CommandPacket(5, ()))
    out = dec.feed(bytes(range(1, 200)) + b"\x00" + frame(good))
    assert out == [good]
    assert dec.bad_frames == 1


def test_random_stream_never_raises() -> None:
    rng = np.random.default_rng(0)
    dec = StreamDecoder()
    for _ in range(2000):
        for p in dec.feed(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8)
                          .tobytes()):
            assert isinstance(codec.decode(p), codec.Malformed | codec.CommandPacket |
                              codec.FeedbackPacket)
    assert dec.bad_frames > 0
