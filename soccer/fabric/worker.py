"""A worker thread for what a service sends after its hot-path message (docs/topics.md).

`BoundedWorker(handle)` runs `handle(item)` on its own thread for every submitted item,
each no earlier than `delay_s` after it was submitted, in order. At most `depth` items
wait: when the worker falls that far behind the oldest is dropped and counted, so memory
stays bounded and the submitter never waits. A failing `handle` is logged, not fatal.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

log = logging.getLogger(__name__)

T = TypeVar("T")


class BoundedWorker(Generic[T]):
    def __init__(
        self, handle: Callable[[T], None], *, name: str, depth: int = 4, delay_s: float = 0.0
    ) -> None:
        self._handle, self.name, self.delay_s = handle, name, delay_s
        self._q: collections.deque[tuple[float, T]] = collections.deque(maxlen=depth)
        self._cv = threading.Condition()
        self._closed = False
        self.submitted = 0
        self.done = 0
        self.dropped = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: T) -> None:
        with self._cv:
            if len(self._q) == self._q.maxlen:
                self.dropped += 1
            self.submitted += 1
            self._q.append((time.monotonic() + self.delay_s, item))
            self._cv.notify_all()

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._q and not self._closed:
                    self._cv.wait()
                if not self._q:
                    return
                due, item = self._q[0]
                wait = due - time.monotonic()
                if wait > 0 and not self._closed:
                    self._cv.wait(wait)
                    continue
                self._q.popleft()
            try:
                self._handle(item)
            except Exception:  # one bad item must not end the worker
                log.exception("%s: could not handle an item", self.name)
            with self._cv:
                self.done += 1
                self._cv.notify_all()

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Wait (bounded) until every submitted item is handled or dropped."""
        with self._cv:
            return self._cv.wait_for(
                lambda: self.done + self.dropped >= self.submitted, timeout_s
            )

    def close(self, timeout_s: float = 2.0) -> None:
        """Handle what is queued (bounded by `timeout_s`), then end the thread."""
        self.flush(timeout_s)
        with self._cv:
            self._closed = True
            self._cv.notify_all()
        self._thread.join(timeout_s)
