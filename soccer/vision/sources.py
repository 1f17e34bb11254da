"""Frame sources (adapters) behind one interface: `read(timeout_s) -> Frame | None`.

- `zenoh`: simbot's virtual camera on `soccer/vision/{camera}/frame` (FrameHeader JSON in
  the attachment, raw pixels in the payload); t_capture from the header.
- `device:N`: `cv2.VideoCapture`; t_capture = wall clock right after `grab()` (the
  closest a driver gets to the exposure; `retrieve()` converts afterwards).
- `file:PATH`: `cv2.VideoCapture` on a video file; t_capture = wall clock once the frame
  is decoded (a file has no exposure time, and its decoding is not the camera's delay).
- `dir:PATH`: a folder of images replayed in name order; t_capture = wall clock once the
  image is decoded (docs/vision.md, "Running").

Malformed input (bad header, wrong payload size, unreadable image) is logged, counted
in `stats` and dropped; the source keeps going.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from soccer.kernel.messages import FrameHeader, MessageError, decode, encode

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm")


class SourceError(RuntimeError):
    """A source that cannot be opened at all (bad spec, missing device or folder)."""


@dataclass
class Frame:
    image: NDArray[np.uint8]
    """(H, W, 3) BGR."""
    t_capture: float
    """Wall-clock exposure time, s."""
    frame: int
    """Sequence number of this camera's frame."""
    t_received: float = 0.0
    """Wall-clock time the frame reached this process (zenoh), else = t_capture."""


@dataclass
class SourceStats:
    received: int = 0
    bad: int = 0
    """Malformed frames dropped (bad header, size, decode)."""
    dropped: int = 0
    """Good frames overwritten before they were processed (we keep only the latest)."""


class FrameSource(Protocol):
    stats: SourceStats
    ended: bool

    def read(self, timeout_s: float) -> Frame | None: ...

    def close(self) -> None: ...


class _RateLog:
    """Log the first few problems, then one in `every`, so a flood stays readable."""

    def __init__(self, first: int = 5, every: int = 100) -> None:
        self.n = 0
        self.first, self.every = first, every

    def __call__(self, msg: str, *args: object) -> None:
        self.n += 1
        if self.n <= self.first or self.n % self.every == 0:
            log.warning(msg + " (bad frames so far: %d)", *args, self.n)


def decode_frame(header_bytes: bytes | None, payload: bytes) -> Frame:
    """Attachment + payload of a frame sample -> Frame; ValueError saying what is wrong."""
    if header_bytes is None:
        raise ValueError("frame without a FrameHeader attachment")
    try:
        hdr = decode(FrameHeader, header_bytes)
    except MessageError as exc:
        raise ValueError(str(exc)) from None
    if len(payload) != hdr.nbytes:
        raise ValueError(
            f"frame {hdr.frame}: payload is {len(payload)} bytes, header says "
            f"{hdr.width}x{hdr.height} {hdr.pixel_format} = {hdr.nbytes}"
        )
    ch = 3 if hdr.pixel_format == "bgr8" else 1
    img: NDArray[np.uint8] = np.frombuffer(payload, np.uint8).reshape(hdr.height, hdr.width, ch)
    if ch == 1:
        img = np.asarray(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), np.uint8)
    return Frame(img, hdr.t_capture, hdr.frame)


def frame_sample(
    image: NDArray[np.uint8], camera: int, frame: int, t_capture: float
) -> tuple[bytes, bytes]:
    """(payload, attachment) for publishing a BGR frame the way simbot does."""
    h, w = image.shape[:2]
    hdr = FrameHeader(camera=camera, frame=frame, t_capture=t_capture, width=w, height=h,
                      pixel_format="gray8" if image.ndim == 2 else "bgr8")
    return np.ascontiguousarray(image).tobytes(), encode(hdr)


class ZenohSource:
    """Latest frame of `soccer/vision/{camera}/frame` (older unprocessed ones are dropped)."""

    def __init__(self, session: object, camera: int) -> None:
        import zenoh

        from soccer.fabric.bus import keys

        self.stats = SourceStats()
        self.ended = False
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        self._warn = _RateLog()
        assert isinstance(session, zenoh.Session)
        self._sub = session.declare_subscriber(keys.frame(camera), self._on_sample)

    def _on_sample(self, sample: object) -> None:
        t_rx = time.time()
        try:
            att = sample.attachment  # type: ignore[attr-defined]
            frame = decode_frame(
                None if att is None else att.to_bytes(),
                sample.payload.to_bytes(),  # type: ignore[attr-defined]
            )
        except Exception as exc:  # noqa: BLE001 - any malformed sample is dropped, never fatal
            self.stats.bad += 1
            self._warn("dropped a malformed frame: %s", exc)
            return
        frame.t_received = t_rx
        with self._cond:
            self.stats.received += 1
            if self._latest is not None:
                self.stats.dropped += 1
            self._latest = frame
            self._cond.notify()

    def read(self, timeout_s: float) -> Frame | None:
        with self._cond:
            if self._latest is None:
                self._cond.wait(timeout_s)
            f, self._latest = self._latest, None
            return f

    def close(self) -> None:
        try:
            self._sub.undeclare()
        except Exception:  # noqa: BLE001 - shutdown path
            pass


class Pacer:
    """Paces a replayed source to `fps` frames a second (0 = as fast as read)."""

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self._next_t = 0.0

    def wait(self, timeout_s: float) -> bool:
        """Sleep until the next frame slot; False if that is more than `timeout_s` away."""
        if self.fps <= 0:
            return True
        now = time.monotonic()
        if self._next_t == 0.0:  # first frame now, not a second's worth of catch-up
            self._next_t = now
        wait = self._next_t - now
        if wait > timeout_s:
            time.sleep(timeout_s)
            return False
        if wait > 0:
            time.sleep(wait)
        self._next_t = max(self._next_t, time.monotonic() - 1.0) + 1.0 / self.fps
        return True


class CaptureSource:
    """`cv2.VideoCapture` on a device index or a video file."""

    def __init__(
        self, target: int | str, clock: Callable[[], float] = time.time,
        fps: float = 0.0, loop: bool = False,
    ) -> None:
        """`fps` > 0 paces a video file to that rate and `loop` rewinds it at its end (a
        recorded video standing in for a camera); both are ignored for a device."""
        self.stats = SourceStats()
        self.ended = False
        self._clock = clock
        self._n = 0
        self._cap = cv2.VideoCapture(target)
        if not self._cap.isOpened():
            raise SourceError(f"cannot open video source {target!r}")
        self._is_file = isinstance(target, str)
        self._fails = 0
        self.pacer = Pacer(fps if self._is_file else 0.0)
        self.loop = loop and self._is_file

    def read(self, timeout_s: float) -> Frame | None:
        if not self.pacer.wait(timeout_s):
            return None
        grabbed = self._cap.grab()
        if not grabbed and self.loop and self.stats.received > 0:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            grabbed = self._cap.grab()
        if not grabbed:
            self._fails += 1
            if self._is_file or self._fails > 50:
                self.ended = True
            return None
        # a device: right after grab(), as near the exposure as we get; a file: once
        # decoded, so decoding is not counted as camera delay
        t = 0.0 if self._is_file else self._clock()
        ok, img = self._cap.retrieve()
        if self._is_file:
            t = self._clock()
        if not ok or img is None:
            self.stats.bad += 1
            log.warning("could not decode a frame from the capture device")
            return None
        self._fails = 0
        self.stats.received += 1
        self._n += 1
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        return Frame(np.asarray(img, np.uint8), t, self._n - 1, t)

    def close(self) -> None:
        self._cap.release()


class DirSource:
    """A folder of images, in name order, optionally paced to `fps` and looped."""

    def __init__(
        self, folder: str | Path, fps: float = 0.0, loop: bool = False,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.stats = SourceStats()
        self.ended = False
        p = Path(folder)
        if not p.is_dir():
            raise SourceError(f"not a folder: {folder}")
        self.files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise SourceError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in {folder}")
        self.pacer, self.loop, self._clock = Pacer(fps), loop, clock
        self._i = 0
        self._n = 0

    def read(self, timeout_s: float) -> Frame | None:
        if self._i >= len(self.files):
            if not self.loop:
                self.ended = True
                return None
            self._i = 0
        if not self.pacer.wait(timeout_s):
            return None
        path = self.files[self._i]
        self._i += 1
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        t = self._clock()  # after decoding: the decode time is not the camera's delay
        if img is None:
            self.stats.bad += 1
            log.warning("skipped unreadable image %s", path)
            return None
        self.stats.received += 1
        self._n += 1
        return Frame(np.asarray(img, np.uint8), t, self._n - 1, t)

    def close(self) -> None:
        pass


def open_source(spec: str, session: object | None, camera: int, fps: float = 0.0,
                loop: bool = False) -> FrameSource:
    """'zenoh' | 'device:N' | 'file:PATH' | 'dir:PATH' -> a FrameSource (SourceError if bad)."""
    kind, _, arg = spec.partition(":")
    if kind == "zenoh":
        if session is None:
            raise SourceError("the zenoh source needs a session")
        return ZenohSource(session, camera)
    if kind == "device":
        try:
            return CaptureSource(int(arg))
        except ValueError:
            raise SourceError(f"device index must be an integer: {spec!r}") from None
    if kind == "file":
        if not Path(arg).is_file():
            raise SourceError(f"no such file: {arg}")
        return CaptureSource(arg, fps=fps, loop=loop)
    if kind == "dir":
        return DirSource(arg, fps=fps, loop=loop)
    raise SourceError(f"unknown source {spec!r}: use zenoh, device:N, file:PATH or dir:PATH")
