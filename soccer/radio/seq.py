"""Pure sequence-number tracking: duplicates and older packets rejected, wrap-around handled.

Serial-number arithmetic (RFC 1982 style) on `bits`-bit counters: `b` is newer than `a`
when 0 < (b - a) mod 2**bits < 2**(bits-1).
"""

from __future__ import annotations

from dataclasses import dataclass, field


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


@dataclass
class FeedbackWindow:
    """Replay window of one robot's authenticated feedback (docs/radio-protocol.md,
    "Feedback after a robot reboots").

    A feedback packet carries the robot's counter (from 1 at every boot, no clock, nothing
    kept across power cycles) and the full 32-bit seq of the command packet it answers
    (`ack`). The host accepts it only if

    1. `ack` is a command seq this host run has sent: `first_sent <= ack < next_seq`
       (mod 2**32). Feedback recorded before that, or by an earlier host run, acknowledges
       a seq the host never sent in this run: rejected ("unsent"); and
    2. `(ack, counter)` is newer than the last accepted pair: `ack` newer, or `ack` equal
       and `counter` newer (serial arithmetic, 32 bits). Duplicates and older packets are
       rejected ("duplicate", "stale").

    A rebooted robot's first feedback answers a command sent after the reboot, so its
    `ack` is newer than anything accepted before: it is accepted although its counter
    restarted, and the window moves on; feedback recorded before the reboot acknowledges
    older commands and stays rejected. `resyncs` counts accepted counter restarts.
    """

    last_ack: int | None = None
    last_counter: int | None = None
    resyncs: int = 0
    rejected: dict[str, int] = field(default_factory=dict)

    def verdict(self, ack: int, counter: int, first_sent: int, next_seq: int) -> str | None:
        """None to accept, else why not; does not change the window."""
        if not (seq_diff(ack, first_sent, 32) >= 0 and seq_diff(next_seq, ack, 32) > 0):
            return "unsent"
        if self.last_ack is None or self.last_counter is None:
            return None
        if ack == self.last_ack:
            if counter == self.last_counter:
                return "duplicate"
            return None if seq_newer(counter, self.last_counter, 32) else "stale"
        return None if seq_newer(ack, self.last_ack, 32) else "stale"

    def accept(self, ack: int, counter: int, first_sent: int, next_seq: int) -> bool:
        why = self.verdict(ack, counter, first_sent, next_seq)
        if why is not None:
            self.rejected[why] = self.rejected.get(why, 0) + 1
            return False
        if self.last_counter is not None and not seq_newer(counter, self.last_counter, 32):
            self.resyncs += 1  # a newer ack with a restarted counter: the robot rebooted
        self.last_ack, self.last_counter = ack, counter
        return True
