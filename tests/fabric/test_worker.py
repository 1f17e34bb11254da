"""The bounded worker: in order, after the delay, bounded when behind, survives failures."""

from __future__ import annotations

import threading
import time

from soccer.fabric.worker import BoundedWorker
from tests.conftest import wait_until


def test_items_are_handled_in_order_no_earlier_than_the_delay() -> None:
    seen: list[tuple[int, float]] = []
    w: BoundedWorker[int] = BoundedWorker(
        lambda i: seen.append((i, time.monotonic())), name="t", delay_s=0.02
    )
    t0 = time.monotonic()
    for i in range(3):
        w.submit(i)
    assert w.flush(5)
    w.close()
    assert [i for i, _ in seen] == [0, 1, 2]
    assert all(t - t0 >= 0.02 for _, t in seen)


def test_a_worker_behind_drops_the_oldest_and_counts_it() -> None:
    gate = threading.Event()
    seen: list[int] = []

    def handle(i: int) -> None:
        gate.wait(5)
        seen.append(i)

    w: BoundedWorker[int] = BoundedWorker(handle, name="t", depth=2)
    w.submit(0)  # taken by the worker, which blocks on the gate
    assert wait_until(lambda: len(w._q) == 0, 5)
    for i in range(1, 6):  # 1..5 wait; only the newest two stay
        w.submit(i)
    assert w.dropped == 3
    gate.set()
    assert w.flush(5)
    w.close()
    assert seen == [0, 4, 5]


def test_a_failing_item_does_not_stop_the_worker(caplog) -> None:
    seen: list[int] = []

    def handle(i: int) -> None:
        if i == 1:
            raise ValueError("bad item")
        seen.append(i)

    w: BoundedWorker[int] = BoundedWorker(handle, name="t")
    for i in range(3):
        w.submit(i)
    assert w.flush(5)
    w.close()
    assert seen == [0, 2] and "could not handle an item" in caplog.text
