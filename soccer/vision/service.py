"""The vision service: frames in, one `soccer/vision/{camera}/detections` out per frame,
and the `soccer/robot/{id}/pose` and `soccer/ball` derived from it after
(`soccer.vision.publish.FramePublisher`).

Thin shell: owns the Zenoh session, the frame source and the clock; detection is
the pure soccer.vision.detect / soccer.vision.aruco code. A robot not seen in a frame gets no
pose. Bad frames are logged and dropped; a bad calibration or colour table stops
the service at start with a clear message.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.fabric.config import ConfigError, ServiceSettings
from soccer.fabric.runner import Run
from soccer.kernel.messages import UnidentifiedRobots, UnknownRobot, encode
from soccer.vision import marker as marker_spec
from soccer.vision.ball import BallTracker
from soccer.vision.detect import Detections
from soccer.vision.geometry import CalibrationError, CameraModel
from soccer.vision.lut import ColorLut, GainAdaptiveLut, LutError

log = logging.getLogger(__name__)


class VisionSettings(ServiceSettings):
    """`soccer-host vision` settings (env `SOCCER_...`, TOML table `[vision]`)."""

    camera: int = 0
    """Camera id (topic and liveliness)."""
    source: str = "zenoh"
    """Frame source: zenoh | device:N | file:PATH | dir:PATH."""
    calibration: Path | None = None
    """Camera JSON (soccer/vision/geometry.py); default: the ideal virtual camera for the frame
    size."""
    colors: Path | None = None
    """Colour table .npz (calibrate-colors); default: derived from the marker definition."""
    marker: Literal["color", "aruco"] = "color"
    """Marker type."""
    pattern: str = "project"
    """Colour pattern: "project", "ssl2010" or a JSON MarkerSpec file (soccer/vision/marker.py)."""
    aruco_dict: str = "DICT_4X4_50"
    """ArUco dictionary, e.g. DICT_4X4_50."""
    fps: float = 0.0
    """Pacing for dir: replay (0 = as fast as possible)."""
    loop: bool = False
    """Replay a dir: source forever."""
    min_confidence: float = 0.0
    """Detections below this confidence are not published."""
    stats_period_s: float = 10.0
    """Log the service's statistics this often, s."""
    derived_delay_ms: float = Field(default=4.0, ge=0.0, le=100.0)
    """Publish each frame's per-robot poses and ball this long after its detection frame,
    when control has answered the frame (docs/topics.md, "The hot path"), ms."""


class Detector(Protocol):
    def detect(self, img: NDArray[np.uint8]) -> Detections: ...


@dataclass
class ServiceStats:
    frames: int = 0
    poses: int = 0
    balls: int = 0
    bad_frames: int = 0
    latency_ms: dict[str, float] = field(default_factory=dict)
    """p50/p99 of t_sent - t_received (vision's own work) and t_sent - t_capture."""


def unidentified_message(
    det: Detections, t_capture: float, t_sent: float, camera: int, frame: int,
) -> UnidentifiedRobots | None:
    """The frame's robots without an id (pure); None when there are none."""
    if not len(det.unknown_team):
        return None
    robots = [
        UnknownRobot(team="blue" if int(t) == marker_spec.BLUE else "yellow", x=float(p[0]),
                     y=float(p[1]), theta=None if np.isnan(p[2]) else float(p[2]),
                     confidence=float(np.clip(c, 0.0, 1.0)))
        for t, p, c in zip(det.unknown_team, det.unknown_poses, det.unknown_confidence,
                           strict=True)
    ][:64]
    return UnidentifiedRobots(camera=camera, frame=frame, t_capture=t_capture, t_sent=t_sent,
                              robots=robots)


class Snapshots:
    """The latest frame, PNG-encoded on request (the `soccer/vision/{camera}/snapshot`
    queryable). Holds a reference only (sources hand out a new array per frame); the
    encoding is done once per frame, however many ask."""

    def __init__(self, camera: int) -> None:
        self.camera = camera
        self._lock = threading.Lock()
        self._frame: tuple[NDArray[np.uint8], int, float] | None = None
        self._png: tuple[int, bytes, bytes] | None = None  # frame number, png, header JSON

    def offer(self, image: NDArray[np.uint8], frame: int, t_capture: float) -> None:
        self._frame = (image, frame, t_capture)  # one reference swap per frame

    def png(self) -> tuple[bytes, bytes] | None:
        """(PNG bytes, FrameHeader JSON) of the latest frame, or None before the first."""
        import cv2

        from soccer.kernel.messages import FrameHeader

        latest = self._frame
        if latest is None:
            return None
        image, frame, t_capture = latest
        with self._lock:
            if self._png is None or self._png[0] != frame:
                ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
                if not ok:
                    return None
                hdr = FrameHeader(camera=self.camera, frame=frame, t_capture=t_capture,
                                  width=image.shape[1], height=image.shape[0],
                                  pixel_format="gray8" if image.ndim == 2 else "bgr8")
                self._png = (frame, buf.tobytes(), hdr.model_dump_json().encode())
            return self._png[1], self._png[2]

    def on_query(self, query) -> None:  # noqa: ANN001 - a zenoh.Query
        import zenoh

        try:
            got = self.png()
        except Exception as exc:  # noqa: BLE001 - the service keeps running
            log.warning("snapshot failed: %s", exc)
            got = None
        key = keys.snapshot(self.camera)
        if got is None:
            query.reply_err(f"camera {self.camera}: no frame yet".encode())
            return
        query.reply(key, got[0], encoding=zenoh.Encoding.IMAGE_PNG, attachment=got[1])


class DetectorFactory:
    """Builds (and caches per frame size) the detector for the configured marker type."""

    def __init__(self, settings: VisionSettings) -> None:
        self.settings = settings
        self.model: CameraModel | None = None
        self.lut: ColorLut | GainAdaptiveLut | None = None
        self.pattern = marker_spec.load_pattern(settings.pattern)
        if settings.calibration is not None:
            self.model = CameraModel.load(settings.calibration)
        if settings.marker == "color":
            if settings.colors is not None:
                self.lut = ColorLut.load(settings.colors)
            else:  # the marker-derived table, following the frame's light level
                self.lut = GainAdaptiveLut()
        else:
            from soccer.vision.aruco import dictionary

            try:
                dictionary(settings.aruco_dict)
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
        self._cache: dict[tuple[int, int], Detector] = {}

    def for_frame(self, width: int, height: int) -> Detector:
        """The detector for this frame size; ValueError if the calibration says otherwise."""
        key = (width, height)
        d = self._cache.get(key)
        if d is not None:
            return d
        if self.model is not None:
            if (self.model.width, self.model.height) != key:
                raise ValueError(
                    f"frame is {width}x{height} but the calibration is for "
                    f"{self.model.width}x{self.model.height}"
                )
            model = self.model
        else:
            model = CameraModel.virtual(width, height)
        if self.settings.marker == "aruco":
            from soccer.vision.aruco import ArucoMarkerDetector

            d = ArucoMarkerDetector(model, self.settings.aruco_dict)
        else:
            from soccer.vision.detect import ColorDetector

            assert self.lut is not None
            from soccer.kernel.field import FIELD

            d = ColorDetector(model, self.lut, pattern=self.pattern, fld=FIELD)
            ppm = model.pixels_per_metre()
            if ppm < 250:
                log.warning("camera scale %.0f px/m: colour markers need >= 250 px/m to be "
                            "read reliably; expect few detections", ppm)
        if len(self._cache) > 4:
            self._cache.clear()
        self._cache[key] = d
        return d


def main(
    settings: VisionSettings,
    *,
    stop: threading.Event | None = None,
    ready: threading.Event | None = None,
    duration_s: float | None = None,
) -> ServiceStats:
    """Run the vision service until `stop`, SIGINT/SIGTERM, `duration_s` or the source ends."""
    from soccer.fabric.runner import serve

    try:
        factory = DetectorFactory(settings)
    except (CalibrationError, LutError, marker_spec.PatternError) as exc:
        raise ConfigError(str(exc)) from None
    return serve(settings.connect, "vision", str(settings.camera),
                 functools.partial(_run, settings, factory), stop=stop, ready=ready,
                 duration_s=duration_s, health_file=settings.health_file)


def _run(settings: VisionSettings, factory: DetectorFactory, run: Run) -> ServiceStats:
    from soccer.fabric.zenoh_bus import ZenohBus
    from soccer.vision.publish import FramePublisher, detection_frame
    from soccer.vision.sources import SourceError, open_source

    stats = ServiceStats()
    cam = settings.camera
    session = run.session
    try:
        source = open_source(settings.source, session, cam, settings.fps, settings.loop)
    except SourceError as exc:
        raise ConfigError(str(exc)) from None
    out = FramePublisher(ZenohBus(session), cam, delay_s=settings.derived_delay_ms / 1e3)
    unknown_pub = out.bus.publisher(keys.unidentified(cam))
    snaps = Snapshots(cam)
    snap_q = session.declare_queryable(keys.snapshot(cam), snaps.on_query)
    tracker = BallTracker()  # the ball is the nearest plausible candidate to its track
    run.announce(f"vision camera {cam} ready: source {settings.source}, "
                 f"marker {settings.marker}")
    own: deque[float] = deque(maxlen=5000)
    total: deque[float] = deque(maxlen=5000)
    next_stats = time.monotonic() + settings.stats_period_s
    try:
        while not run.done():
            if time.monotonic() >= next_stats:
                next_stats += settings.stats_period_s
                stats.latency_ms = _percentiles(own, total)
                log.info("vision camera %d: %s, source %s", cam, stats, source.stats)
            frame = source.read(0.1)
            if frame is None:
                if source.ended:
                    log.info("source %s ended", settings.source)
                    break
                continue
            h, w = frame.image.shape[:2]
            snaps.offer(frame.image, frame.frame, frame.t_capture)
            try:
                det = factory.for_frame(w, h).detect(frame.image)
            except ValueError as exc:
                stats.bad_frames += 1
                if stats.bad_frames <= 5 or stats.bad_frames % 100 == 0:
                    log.warning("dropped frame %d: %s (bad frames so far: %d)",
                                frame.frame, exc, stats.bad_frames)
                continue
            stats.frames += 1
            t_sent = time.time()
            cands = det.balls if len(det.balls) or det.ball is None else det.ball[None]
            ball = tracker.update(cands, frame.t_capture)
            msg = detection_frame(det, frame.t_capture, t_sent, cam, frame.frame,
                                  settings.min_confidence, ball=ball)
            out.publish(msg)
            stats.poses += len(msg.robots)
            stats.balls += msg.ball is not None
            own.append(t_sent - frame.t_received)
            total.append(t_sent - frame.t_capture)
            unknown = unidentified_message(det, frame.t_capture, t_sent, cam, frame.frame)
            if unknown is not None:
                unknown_pub.put(encode(unknown))
    finally:
        stats.latency_ms = _percentiles(own, total)
        source.close()
        out.close()
        run.close()
        bus.close_quietly([unknown_pub, snap_q])
        log.info("vision camera %d stopped: %s, source %s", cam, stats, source.stats)
    stats.bad_frames += source.stats.bad
    return stats


def _percentiles(own: deque[float], total: deque[float]) -> dict[str, float]:
    if not own:
        return {}
    o, t = np.array(own) * 1e3, np.array(total) * 1e3
    return {"own_p50": round(float(np.percentile(o, 50)), 2),
            "own_p99": round(float(np.percentile(o, 99)), 2),
            "since_capture_p50": round(float(np.percentile(t, 50)), 2),
            "since_capture_p99": round(float(np.percentile(t, 99)), 2)}
