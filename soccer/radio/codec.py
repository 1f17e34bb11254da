"""Pure wire codec of the radio link (docs/radio-protocol.md is the normative text).

Packets fit a 32-byte nRF24L01-class payload. All multi-byte integers are little-endian.

    byte 0      version (high nibble, = 1) | packet type (low nibble: 1 command, 2 feedback)
    byte 1      flags: bits 0-2 entry count (command) / 0 (feedback), bit 3 AUTH, bit 4 ESTOP_ALL,
                bits 5-7 reserved (0)
    bytes 2-3   seq, uint16 (low half of the 32-bit sequence number)
    [2 bytes    seq_hi, uint16, only with AUTH: the high half]
    body        command: count x 4-byte entries; feedback: 12 bytes, 14 with AUTH (the
                last 2: last_seq_hi, the high half of the acknowledged command seq)
    [4 bytes    MAC: HMAC-SHA256(key, every byte before it) truncated, only with AUTH]
    4 bytes     CRC-32/ISO-HDLC of every byte before it

Commanded wheel speeds are 12-bit two's complement in units of 0.05 rad/s (range
+-102.35 rad/s), saturated on encode; measured ones (feedback) int16 in 0.01 rad/s.
Nothing here raises on bad input from the wire: `decode` returns a `Malformed` with a reason.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import struct
import zlib
from dataclasses import dataclass
from typing import Final

VERSION: Final = 1
TYPE_COMMAND: Final = 1
TYPE_FEEDBACK: Final = 2

MAX_PACKET: Final = 32
HEADER_LEN: Final = 4
SEQ_HI_LEN: Final = 2
MAC_LEN: Final = 4
CRC_LEN: Final = 4
ENTRY_LEN: Final = 4
FEEDBACK_BODY_LEN: Final = 12
FEEDBACK_ACK_HI_LEN: Final = 2  # AUTH only: high half of the acknowledged command seq

FLAG_COUNT_MASK: Final = 0x07
FLAG_AUTH: Final = 0x08
FLAG_ESTOP_ALL: Final = 0x10
FLAG_RESERVED: Final = 0xE0

ENTRY_STOP: Final = 0x20
ENTRY_ESTOP: Final = 0x40
ENTRY_RESERVED: Final = 0x80
ID_MASK: Final = 0x1F

STATUS_WATCHDOG: Final = 0x01  # feedback: wheels forced to zero by the command watchdog
STATUS_ESTOP: Final = 0x02  # feedback: e-stop active
STATUS_STOP: Final = 0x04  # feedback: last applied command had STOP
STATUS_LOW_BATTERY: Final = 0x08
STATUS_RESERVED: Final = 0xF0  # bits 4-7: sent as 0, ignored on receipt

WHEEL_LSB: Final = 0.05
"""rad/s per count of a commanded wheel-speed field (12-bit, two's complement)."""
WHEEL_COUNTS: Final = 2047
WHEEL_SCALE: Final = 20.0  # counts per rad/s (decode divides, for exact decimals)
WHEEL_MAX: Final = WHEEL_COUNTS * WHEEL_LSB  # 102.35 rad/s
FB_WHEEL_LSB: Final = 0.01
"""rad/s per count of a measured wheel-speed field in feedback (int16)."""
FB_WHEEL_MAX: Final = 32767 * FB_WHEEL_LSB
FB_WHEEL_SCALE: Final = 100.0

MAX_ENTRIES_PLAIN: Final = (MAX_PACKET - HEADER_LEN - CRC_LEN) // ENTRY_LEN  # 6
# 4 with AUTH:
MAX_ENTRIES_AUTH: Final = (MAX_PACKET - HEADER_LEN - SEQ_HI_LEN - MAC_LEN - CRC_LEN) // ENTRY_LEN


def crc32(data: bytes | bytearray | memoryview) -> int:
    """CRC-32/ISO-HDLC (poly 0x04C11DB7 reflected, init and xorout 0xFFFFFFFF; check
    0xCBF43926), the zlib/Ethernet CRC.

    zlib's C implementation; equality with the `crc` package's catalogue entry
    `Crc32.CRC32` is checked by the tests.
    """
    return zlib.crc32(data)


KEY_MIN_LEN: Final = 16
KEY_MAX_LEN: Final = 64


def parse_key(key_hex: str) -> bytes:
    """A link key from hex: 16..64 bytes (128-512 bits); ValueError saying why not."""
    try:
        key = bytes.fromhex(key_hex)
    except ValueError:
        raise ValueError("key must be hex digits (e.g. from `openssl rand -hex 16`)") from None
    if not KEY_MIN_LEN <= len(key) <= KEY_MAX_LEN:
        raise ValueError(f"key must be {KEY_MIN_LEN}..{KEY_MAX_LEN} bytes "
                         f"({2 * KEY_MIN_LEN}..{2 * KEY_MAX_LEN} hex digits), got {len(key)}")
    return key


def mac4(key: bytes, data: bytes | bytearray | memoryview) -> bytes:
    """HMAC-SHA256(key, data) truncated to its first 4 bytes."""
    return hmac.new(key, data, hashlib.sha256).digest()[:MAC_LEN]


@dataclass(frozen=True)
class WheelEntry:
    """One robot's command in a command packet. Speeds in rad/s, quantised to 0.05 rad/s
    (`WHEEL_LSB`) on the wire; with `stop` or `estop` they are sent as 0 whatever is given
    here and ignored on receipt (decoded as 0)."""

    robot_id: int
    omega_left: float
    omega_right: float
    stop: bool = False
    estop: bool = False


@dataclass(frozen=True)
class CommandPacket:
    seq: int  # 32-bit with AUTH, else 16-bit
    entries: tuple[WheelEntry, ...]
    estop_all: bool = False


@dataclass(frozen=True)
class FeedbackPacket:
    seq: int  # the robot's own feedback counter, from 1 at boot (32-bit with AUTH, else 16)
    robot_id: int
    status: int  # STATUS_* bits
    last_seq: int  # seq of the last command packet applied: 16-bit, the full 32 with AUTH
    omega_left: float  # measured wheel speeds, rad/s
    omega_right: float
    battery_v: float  # volts, 1 mV resolution
    rx_bad: int  # uint16 wrapping count of malformed packets the robot dropped


@dataclass(frozen=True)
class Malformed:
    reason: str  # short token: "length", "crc", "version", "type", "reserved", "count", "mac", ...


Packet = CommandPacket | FeedbackPacket


def _counts(omega: float, lsb: float, top: int) -> int:
    """round(omega / lsb) with ties away from zero (C `lround`, in IEEE double),
    saturated to +-top; NaN -> 0."""
    if omega != omega:  # NaN
        return 0
    if abs(omega) >= top * lsb:
        return top if omega > 0 else -top
    q = abs(omega / lsb)
    n = math.floor(q)
    n += 1 if q - n >= 0.5 else 0  # q - n is exact: no double rounding
    return max(-top, min(top, n if omega >= 0 else -n))


def wheel_to_counts(omega: float) -> int:
    """Commanded rad/s -> 12-bit counts of 0.05 rad/s, rounded (ties away from zero),
    saturated (NaN -> 0)."""
    return _counts(omega, WHEEL_LSB, WHEEL_COUNTS)


def fb_wheel_to_counts(omega: float) -> int:
    """Measured rad/s -> int16 counts of 0.01 rad/s, rounded (ties away from zero),
    saturated (NaN -> 0)."""
    return _counts(omega, FB_WHEEL_LSB, 32767)


def _frame(ptype: int, flags: int, seq: int, body: bytes, key: bytes | None) -> bytes:
    if key is not None:
        flags |= FLAG_AUTH
        b0 = (VERSION << 4) | ptype
        head = struct.pack("<BBHH", b0, flags, seq & 0xFFFF, (seq >> 16) & 0xFFFF)
        data = head + body
        data += mac4(key, data)
    else:
        data = struct.pack("<BBH", (VERSION << 4) | ptype, flags, seq & 0xFFFF) + body
    return data + struct.pack("<I", crc32(data))


def encode_command(pkt: CommandPacket, key: bytes | None = None) -> bytes:
    """Encode a command packet; ValueError if it cannot be expressed (too many entries, bad id)."""
    limit = MAX_ENTRIES_AUTH if key is not None else MAX_ENTRIES_PLAIN
    if not 0 <= len(pkt.entries) <= limit:
        raise ValueError(f"{len(pkt.entries)} entries; at most {limit} fit one packet")
    body = bytearray()
    for e in pkt.entries:
        if not 0 <= e.robot_id <= ID_MASK:
            raise ValueError(f"robot id {e.robot_id} outside 0..31")
        b0 = e.robot_id | (ENTRY_STOP if e.stop else 0) | (ENTRY_ESTOP if e.estop else 0)
        if e.stop or e.estop:
            wl = wr = 0  # STOP / ESTOP: wheel fields sent as 0, ignored on receipt
        else:
            wl = wheel_to_counts(e.omega_left) & 0xFFF
            wr = wheel_to_counts(e.omega_right) & 0xFFF
        body += struct.pack("<BHB", b0, wl | (wr & 0xF) << 12, wr >> 4)
    flags = len(pkt.entries) | (FLAG_ESTOP_ALL if pkt.estop_all else 0)
    return _frame(TYPE_COMMAND, flags, pkt.seq, bytes(body), key)


def encode_feedback(pkt: FeedbackPacket, key: bytes | None = None) -> bytes:
    if not 0 <= pkt.robot_id <= ID_MASK:
        raise ValueError(f"robot id {pkt.robot_id} outside 0..31")
    mv = max(0, min(0xFFFF, round(pkt.battery_v * 1000.0)))
    body = struct.pack(
        "<BBHhhHH",
        pkt.robot_id,
        pkt.status & ~STATUS_RESERVED & 0xFF,  # bits 4-7 sent as 0
        pkt.last_seq & 0xFFFF,
        fb_wheel_to_counts(pkt.omega_left),
        fb_wheel_to_counts(pkt.omega_right),
        mv,
        pkt.rx_bad & 0xFFFF,
    )
    if key is not None:  # the full acknowledged seq: the host's freshness proof
        body += struct.pack("<H", (pkt.last_seq >> 16) & 0xFFFF)
    return _frame(TYPE_FEEDBACK, 0, pkt.seq, body, key)


def decode(data: bytes | bytearray | memoryview, key: bytes | None = None) -> Packet | Malformed:
    """Decode one packet. Never raises: anything invalid comes back as `Malformed(reason)`.

    With `key` set, packets without AUTH or with a wrong MAC are rejected ("auth"/"mac");
    without a key, AUTH packets are rejected ("auth") since they cannot be verified.
    Sequence/replay checks are not done here (see soccer.radio.seq).
    """
    try:
        raw = bytes(data)
    except (TypeError, ValueError):
        return Malformed("type")
    n = len(raw)
    if n < HEADER_LEN + CRC_LEN or n > MAX_PACKET:
        return Malformed("length")
    (crc_rx,) = struct.unpack_from("<I", raw, n - CRC_LEN)
    if crc32(memoryview(raw)[: n - CRC_LEN]) != crc_rx:
        return Malformed("crc")
    b0, flags, seq = struct.unpack_from("<BBH", raw, 0)
    if b0 >> 4 != VERSION:
        return Malformed("version")
    ptype = b0 & 0x0F
    if flags & FLAG_RESERVED:
        return Malformed("reserved")
    auth = bool(flags & FLAG_AUTH)
    if auth != (key is not None):
        return Malformed("auth")
    off = HEADER_LEN
    end = n - CRC_LEN
    if auth:
        end -= MAC_LEN
        if end < HEADER_LEN + SEQ_HI_LEN:
            return Malformed("length")
        (seq_hi,) = struct.unpack_from("<H", raw, off)
        seq |= seq_hi << 16
        off += SEQ_HI_LEN
        assert key is not None
        if not hmac.compare_digest(mac4(key, raw[:end]), raw[end : end + MAC_LEN]):
            return Malformed("mac")
    body = raw[off:end]
    if ptype == TYPE_COMMAND:
        return _decode_command(flags, seq, body, auth)
    if ptype == TYPE_FEEDBACK:
        return _decode_feedback(flags, seq, body, auth)
    return Malformed("type")


def _decode_command(flags: int, seq: int, body: bytes, auth: bool) -> CommandPacket | Malformed:
    count = flags & FLAG_COUNT_MASK
    if count > (MAX_ENTRIES_AUTH if auth else MAX_ENTRIES_PLAIN):
        return Malformed("count")
    if len(body) != count * ENTRY_LEN:
        return Malformed("length")
    entries = []
    seen = 0
    for i in range(count):
        b0, lo, hi = struct.unpack_from("<BHB", body, i * ENTRY_LEN)
        if b0 & ENTRY_RESERVED:
            return Malformed("reserved")
        word = lo | hi << 16
        cl, cr = _s12(word & 0xFFF), _s12(word >> 12)
        if cl == -2048 or cr == -2048:
            return Malformed("range")
        rid = b0 & ID_MASK
        if seen & (1 << rid):
            return Malformed("duplicate-id")
        seen |= 1 << rid
        stop, estop = bool(b0 & ENTRY_STOP), bool(b0 & ENTRY_ESTOP)
        if stop or estop:
            cl = cr = 0  # the wheel fields of a STOP / ESTOP entry are ignored on receipt
        entries.append(WheelEntry(rid, cl / WHEEL_SCALE, cr / WHEEL_SCALE, stop, estop))
    return CommandPacket(seq, tuple(entries), bool(flags & FLAG_ESTOP_ALL))


def _decode_feedback(flags: int, seq: int, body: bytes, auth: bool) -> FeedbackPacket | Malformed:
    if flags & (FLAG_COUNT_MASK | FLAG_ESTOP_ALL):
        return Malformed("reserved")
    if len(body) != FEEDBACK_BODY_LEN + (FEEDBACK_ACK_HI_LEN if auth else 0):
        return Malformed("length")
    rid, status, last, cl, cr, mv, bad = struct.unpack_from("<BBHhhHH", body)
    if auth:
        last |= struct.unpack_from("<H", body, FEEDBACK_BODY_LEN)[0] << 16
    if rid > ID_MASK:
        return Malformed("range")
    if cl == -32768 or cr == -32768:
        return Malformed("range")
    status &= ~STATUS_RESERVED  # bits 4-7 ignored on receipt (reserved for later use)
    return FeedbackPacket(seq, rid, status, last, cl / FB_WHEEL_SCALE, cr / FB_WHEEL_SCALE,
                          mv / 1000.0, bad)


def _s12(v: int) -> int:
    return v - 0x1000 if v & 0x800 else v


def pack_commands(
    entries: list[WheelEntry], first_seq: int, *, key: bytes | None = None,
    estop_all: bool = False, seq_bits: int = 16,
) -> list[CommandPacket]:
    """Split entries into as few packets as fit (ceil(n / capacity)); consecutive seqs.

    With no entries but `estop_all`, one empty e-stop packet is produced.
    """
    cap = MAX_ENTRIES_AUTH if key is not None else MAX_ENTRIES_PLAIN
    mask = (1 << seq_bits) - 1
    chunks = [entries[i : i + cap] for i in range(0, len(entries), cap)] or (
        [[]] if estop_all else []
    )
    return [
        CommandPacket((first_seq + k) & mask, tuple(c), estop_all) for k, c in enumerate(chunks)
    ]


def quantise(omega: float) -> float:
    """The commanded wheel speed a robot will see for `omega` (rad/s)."""
    return wheel_to_counts(omega) / WHEEL_SCALE


def quantise_feedback(omega: float) -> float:
    """The measured wheel speed the host will see for `omega` (rad/s)."""
    return fb_wheel_to_counts(omega) / FB_WHEEL_SCALE
