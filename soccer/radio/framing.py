"""Pure COBS framing for byte streams (serial): each packet COBS-encoded, then one 0x00.

`StreamDecoder` resynchronises after garbage: bytes up to the next 0x00 are one frame
candidate; a candidate that is not valid COBS or is longer than a packet can be is counted
(`bad_frames`) and dropped; an empty one (two delimiters in a row, an idle line) is
ignored and not counted.
"""

from __future__ import annotations

from cobs import cobs

from soccer.radio.codec import MAX_PACKET

DELIMITER = b"\x00"
MAX_ENCODED = MAX_PACKET + 2  # COBS adds at most ceil(n/254) bytes; 1 for n <= 254


def frame(packet: bytes) -> bytes:
    """COBS-encode one packet and append the 0x00 delimiter."""
    return cobs.encode(packet) + DELIMITER


class StreamDecoder:
    """Feed arbitrary chunks of a byte stream; get back complete decoded packets."""

    def __init__(self, max_encoded: int = MAX_ENCODED) -> None:
        self._buf = bytearray()
        self._max = max_encoded
        self._overflow = False
        self.bad_frames = 0
        self.frames = 0

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[bytes]:
        out: list[bytes] = []
        data = bytes(chunk)
        start = 0
        while True:
            i = data.find(0, start)
            if i < 0:
                self._append(data[start:])
                break
            self._append(data[start:i])
            self._finish(out)
            start = i + 1
        return out

    def _append(self, b: bytes) -> None:
        if self._overflow or not b:
            return
        if len(self._buf) + len(b) > self._max:
            self._overflow = True
            self._buf.clear()
            return
        self._buf += b

    def _finish(self, out: list[bytes]) -> None:
        if self._overflow:
            self._overflow = False
            self.bad_frames += 1
            return
        if not self._buf:
            return  # back-to-back delimiters: an idle line, not an error
        enc = bytes(self._buf)
        self._buf.clear()
        try:
            pkt = cobs.decode(enc)
        except cobs.DecodeError:
            self.bad_frames += 1
            return
        self.frames += 1
        out.append(pkt)
