"""`soccer-host replay`: a recording (soccer/tools/record.py) published back onto Zenoh
with its original timing. MCAP has no attachment, so the per-robot topics that vision and
control derive from their hot-path messages are marked `derived` again when the file
holds those (docs/topics.md, "The hot path")."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from soccer.tools.record import (
    MESSAGE_TYPES,
    is_frame_key,
    message_type,
    raw_image_to_frame,
    read_messages,
    summary_counts,
)

log = logging.getLogger(__name__)


def replay_offsets_s(log_times_ns: list[int], speed: float) -> list[float]:
    """When (s after the start) each message is due: original gaps divided by `speed`."""
    if speed <= 0:
        raise ValueError("speed must be positive")
    if not log_times_ns:
        return []
    t0 = log_times_ns[0]
    return [(t - t0) / 1e9 / speed for t in log_times_ns]


def derived_topics(topics: set[str] | list[str]) -> set[str]:
    """The recorded per-robot topics that replay marks derived: `pose` when the recording
    has detection frames, `cmd` when it has command batches."""
    kinds = {message_type(t) for t in topics}
    tails = ({"pose"} if MESSAGE_TYPES["detectionframe"] in kinds else set()) | (
        {"cmd"} if MESSAGE_TYPES["cmdbatch"] in kinds else set()
    )
    return {
        t for t in topics
        if len(p := t.split("/")) == 4 and p[:2] == ["soccer", "robot"] and p[3] in tails
    }


def replay(
    session: Any,
    path: Path | str,
    *,
    speed: float = 1.0,
    stop: threading.Event | None = None,
    duration_s: float | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> dict[str, int]:
    """Publish a recording back onto Zenoh with its original timing; returns counts."""
    from soccer.fabric import bus

    if not 0.01 <= speed <= 100.0:
        raise ValueError(f"speed must be within 0.01..100, got {speed}")
    stop = stop or threading.Event()
    sent: dict[str, int] = {}
    marked = derived_topics(list(summary_counts(path)))
    start = clock()
    t0: int | None = None
    for m in read_messages(path):
        if t0 is None:
            t0 = m.log_time_ns
        due = replay_offsets_s([t0, m.log_time_ns], speed)[1]
        if duration_s is not None and due > duration_s:
            break
        wait = start + due - clock()
        if wait > 0 and stop.wait(wait):
            break
        if stop.is_set():
            break
        if is_frame_key(m.topic):
            try:
                header, pixels = raw_image_to_frame(m.data)
            except (ValueError, KeyError) as exc:
                log.warning("replay: skipped an unreadable frame on %s: %s", m.topic, exc)
                continue
            session.put(m.topic, pixels, attachment=header)
        else:
            att = bus.keys.DERIVED if m.topic in marked else None
            session.put(m.topic, m.data, encoding=bus.JSON, attachment=att)
        sent[m.topic] = sent.get(m.topic, 0) + 1
    return sent
