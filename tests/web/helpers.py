"""Message builders for web tests."""

from __future__ import annotations

import time

from soccer.fabric import bus
from soccer.fabric.bus import keys
from soccer.kernel.messages import Command, Feedback, Pose2D, PoseError, Telemetry


def telemetry(rid: int, t: float | None = None, x: float = 0.5, **kw: object) -> Telemetry:
    fields: dict[str, object] = dict(
        robot_id=rid,
        t=time.time() if t is None else t,
        state="tracking",
        controller="pfc-delay",
        measured=Pose2D(x=x, y=0.25, theta=0.1),
        reference=Pose2D(x=x + 0.03, y=0.29, theta=0.1),
        goal=Pose2D(x=2.0, y=2.0, theta=1.57),
        error=PoseError(x=0.03, y=0.04, theta=0.0, d=0.034),
        delay=0.15,
        tracking_error=0.05,
        command=Command(v=0.4, omega=0.1, omega_left=19.0, omega_right=21.0),
    )
    fields.update(kw)
    return Telemetry(**fields)  # type: ignore[arg-type]


def publish_telemetry(session: object, rid: int, **kw: object) -> Telemetry:
    msg = telemetry(rid, **kw)
    bus.put(session, keys.telemetry(rid), msg)  # type: ignore[arg-type]
    return msg


def feedback(rid: int, link: float = 0.97) -> Feedback:
    return Feedback(robot_id=rid, t=time.time(), omega_left=19.0, omega_right=21.0,
                    battery_v=7.4, last_seq=12, link_quality=link)
