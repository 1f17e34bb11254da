"""Seeded fault injection for any transport: loss, corruption, duplication, reordering, delay.

`FaultInjector` is pure (seeded rng, time passed in): `apply(packet, now)` returns the
(release_time, bytes) pairs to deliver. `FaultyTransport` wraps any `Transport` with it.
Corruption flips 1..`max_bit_flips` distinct bits (default 3), so a correct CRC catches
every corrupted packet and counts can be compared exactly.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from soccer.radio.transport import LinkErrors, Transport


@dataclass(frozen=True)
class FaultConfig:
    loss: float = 0.0  # probability a packet is dropped
    corrupt: float = 0.0  # probability a (delivered) packet gets bit flips
    duplicate: float = 0.0  # probability a packet is delivered twice
    reorder: float = 0.0  # probability a packet is held back behind the next one
    delay_s: float = 0.0  # fixed extra latency
    jitter_s: float = 0.0  # uniform extra latency in [0, jitter_s]
    max_bit_flips: int = 3

    @classmethod
    def parse(cls, spec: str) -> FaultConfig:
        """'loss=0.3,corrupt=0.1,duplicate=0.1,reorder=0.05,delay_ms=5' -> FaultConfig."""
        kw: dict[str, float | int] = {}
        for part in spec.replace(" ", "").split(","):
            if not part:
                continue
            k, _, v = part.partition("=")
            k = k.replace("-", "_")
            if k in ("delay_ms", "jitter_ms"):
                kw[k[:-3] + "_s"] = float(v) / 1000.0
            elif k == "max_bit_flips":
                kw[k] = int(v)
            elif k in ("loss", "corrupt", "duplicate", "reorder", "delay_s", "jitter_s"):
                kw[k] = float(v)
            else:
                raise ValueError(f"unknown fault {k!r}")
        cfg = cls(**kw)  # type: ignore[arg-type]
        for name in ("loss", "corrupt", "duplicate", "reorder"):
            p = getattr(cfg, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name}={p} is not a probability")
        return cfg

    @property
    def active(self) -> bool:
        return any((self.loss, self.corrupt, self.duplicate, self.reorder, self.delay_s,
                    self.jitter_s))


@dataclass
class FaultCounts:
    offered: int = 0
    dropped: int = 0
    corrupted: int = 0  # delivered copies with flipped bits
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0  # copies handed on (incl. duplicates and corrupted ones)


@dataclass
class FaultInjector:
    config: FaultConfig
    seed: int = 0
    counts: FaultCounts = field(default_factory=FaultCounts)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._held: bytes | None = None

    def corrupt_bytes(self, pkt: bytes) -> bytes:
        nbits = len(pkt) * 8
        if nbits == 0:
            return pkt
        k = int(self._rng.integers(1, min(self.config.max_bit_flips, nbits) + 1))
        buf = bytearray(pkt)
        for b in self._rng.choice(nbits, size=k, replace=False):
            buf[int(b) // 8] ^= 1 << (int(b) % 8)
        return bytes(buf)

    def apply(self, pkt: bytes, now: float) -> list[tuple[float, bytes]]:
        """Fate of one packet offered at time `now` (s): what to deliver, and when."""
        c, cfg, rng = self.counts, self.config, self._rng
        c.offered += 1
        if rng.random() < cfg.loss:
            c.dropped += 1
            released = self._release_held(now)
            c.delivered += len(released)
            return released
        copies = [pkt]
        if rng.random() < cfg.duplicate:
            c.duplicated += 1
            copies.append(pkt)
        out: list[tuple[float, bytes]] = []
        for p in copies:
            if rng.random() < cfg.corrupt:
                p = self.corrupt_bytes(p)
                c.corrupted += 1
            t = now + cfg.delay_s + (rng.random() * cfg.jitter_s if cfg.jitter_s else 0.0)
            out.append((t, p))
        if self._held is None and rng.random() < cfg.reorder:
            c.reordered += 1
            self._held = out[0][1]
            out = out[1:]
        else:
            out += self._release_held(now)
        c.delivered += len(out)
        return out

    def _release_held(self, now: float) -> list[tuple[float, bytes]]:
        if self._held is None:
            return []
        held, self._held = self._held, None
        return [(now + self.config.delay_s, held)]

    def flush(self, now: float) -> list[tuple[float, bytes]]:
        """Release a held-back packet (end of stream)."""
        out = self._release_held(now)
        self.counts.delivered += len(out)
        return out


class FaultyTransport:
    """Any Transport with injected faults on send (`tx`) and/or on receive (`rx`)."""

    def __init__(
        self,
        inner: Transport,
        tx: FaultConfig | None = None,
        rx: FaultConfig | None = None,
        seed: int = 0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.inner = inner
        self.name = f"faulty({inner.name})"
        self._clock = clock
        self.tx = FaultInjector(tx, seed) if tx and tx.active else None
        self.rx = FaultInjector(rx, seed + 1) if rx and rx.active else None
        self._tx_q: list[tuple[float, int, bytes]] = []
        self._rx_q: list[tuple[float, int, bytes]] = []
        self._n = itertools.count()

    @property
    def bad_frames(self) -> int:
        return self.inner.bad_frames

    @property
    def errors(self) -> LinkErrors:
        return self.inner.errors

    def _flush_tx(self, now: float) -> None:
        while self._tx_q and self._tx_q[0][0] <= now:
            self.inner.send(heapq.heappop(self._tx_q)[2])

    def send(self, packet: bytes) -> None:
        now = self._clock()
        if self.tx is None:
            self.inner.send(packet)
            return
        for t, p in self.tx.apply(packet, now):
            heapq.heappush(self._tx_q, (t, next(self._n), p))
        self._flush_tx(now)

    def recv(self, timeout_s: float) -> bytes | None:
        deadline = self._clock() + timeout_s
        while True:
            now = self._clock()
            self._flush_tx(now)
            if self._rx_q and self._rx_q[0][0] <= now:
                return heapq.heappop(self._rx_q)[2]
            remaining = deadline - now
            if remaining < 0:
                return None
            step = min(remaining, 0.005) if (self._tx_q or self._rx_q) else remaining
            pkt = self.inner.recv(step)
            if pkt is None:
                if remaining <= 0:
                    return None
                continue
            if self.rx is None:
                return pkt
            for t, p in self.rx.apply(pkt, self._clock()):
                heapq.heappush(self._rx_q, (t, next(self._n), p))

    def close(self) -> None:
        now = self._clock() + 1e9
        self._flush_tx(now)
        self.inner.close()
