"""Pure sequence-number tracking: duplicates and older packets rejected, wrap-around handled.

Serial-number arithmetic (RFC 1982 style) on `bits`-bit counters: `b` is newer than `a`
when 0 < (b - a) mod 2**bits < 2**(bits-1).
"""

from __future__ import annotations

from dataclasses import dataclass


def seq_newer(b: int, a: int, bits: int = 16) -> bool:
    """True when sequence number `b` comes after `a` (mod 2**bits)."""
    d = (b - a) % (1 << bits)
    return 0 < d < (1 << (bits - 1))


def seq_diff(b: int, a: int, bits: int = 16) -> int:
    """Signed distance b - a in (-2**(bits-1), 2**(bits-1)]."""
    half = 1 << (bits - 1)
    d = (b - a) % (1 << bits)
    return d - (1 << bits) if d > half else d


@dataclass
class SeqTracker:
    """Accepts strictly newer sequence numbers only.

    `resync()` forgets the last value so the next packet is accepted whatever its number
    (used by the firmware after its watchdog fired, unauthenticated links only).
    """

    bits: int = 16
    last: int | None = None
    duplicates: int = 0
    stale: int = 0

    def accept(self, seq: int) -> bool:
        if self.last is not None:
            if seq == self.last:
                self.duplicates += 1
                return False
            if not seq_newer(seq, self.last, self.bits):
                self.stale += 1
                return False
        self.last = seq
        return True

    def resync(self) -> None:
        self.last = None
