"""Live camera frames for the /calibrate page (soccer/web/calibrate.py), checked (pure).

A frame comes from the vision service's `soccer/vision/{camera}/snapshot` queryable as
PNG bytes with the frame's `FrameHeader` JSON as the attachment (docs/topics.md).
"""

from __future__ import annotations

from dataclasses import dataclass

from soccer.kernel.messages import FrameHeader, MessageError, decode

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class LiveFrame:
    """A camera frame as the vision service sent it: PNG bytes and the frame's header."""

    png: bytes
    header: FrameHeader


class FrameError(ValueError):
    """A snapshot reply that is not a usable frame; the text says why."""


def live_frame(payload: bytes, attachment: bytes | None, max_bytes: int) -> LiveFrame:
    """Check one snapshot reply (pure): a PNG of at most `max_bytes`, a valid header."""
    if len(payload) > max_bytes:
        raise FrameError(f"frame of {len(payload)} bytes is over the {max_bytes}-byte limit")
    if not payload.startswith(PNG_MAGIC):
        raise FrameError("the reply is not a PNG image")
    if not attachment:
        raise FrameError("the reply has no frame header")
    try:
        hdr = decode(FrameHeader, attachment)
    except MessageError as exc:
        raise FrameError(f"bad frame header: {exc}") from None
    return LiveFrame(payload, hdr)
