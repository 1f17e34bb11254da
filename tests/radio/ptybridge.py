"""Test helper: two pty pairs joined through their masters, like `socat pty pty`.

Each side opens a slave path (`/dev/pts/N`) as a serial port; the bridge copies bytes
between the masters and can corrupt the byte stream on the way (seeded).
"""

from __future__ import annotations

import os
import select
import threading
import tty

import numpy as np


class PtyBridge:
    def __init__(self, flip_prob: float = 0.0, garbage_prob: float = 0.0, seed: int = 0) -> None:
        self._m = []
        self.paths = []
        for _ in range(2):
            m, s = os.openpty()
            tty.setraw(s)
            self._m.append(m)
            self.paths.append(os.ttyname(s))
            self._slaves = getattr(self, "_slaves", []) + [s]
        self.flip_prob = flip_prob
        self.garbage_prob = garbage_prob
        self.rng = np.random.default_rng(seed)
        self.bytes = [0, 0]
        self.flipped = 0
        self.garbage = 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _mangle(self, data: bytes) -> bytes:
        if not (self.flip_prob or self.garbage_prob):
            return data
        buf = bytearray(data)
        flips = np.flatnonzero(self.rng.random(len(buf)) < self.flip_prob)
        for i in flips:
            buf[int(i)] ^= 1 << int(self.rng.integers(0, 8))
        self.flipped += len(flips)
        if self.rng.random() < self.garbage_prob:
            self.garbage += 1
            n = int(self.rng.integers(1, 40))
            buf += self.rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        return bytes(buf)

    def _run(self) -> None:
        a, b = self._m
        while not self._stop.is_set():
            r, _, _ = select.select([a, b], [], [], 0.05)
            for fd in r:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    continue
                other = b if fd == a else a
                self.bytes[0 if fd == a else 1] += len(data)
                try:
                    os.write(other, self._mangle(data))
                except OSError:
                    pass

    def close(self) -> None:
        self._stop.set()
        self._t.join(2)
        for fd in self._m + self._slaves:
            try:
                os.close(fd)
            except OSError:
                pass
