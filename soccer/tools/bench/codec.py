"""`soccer-host bench codec`: the hot path's encode/decode options, side by side.

For an N-robot `DetectionFrame` (decoded by control) and `CmdBatch` (encoded by control,
decoded by radio), and N `Telemetry` (encoded by control's outbox): pydantic
(`model_validate_json`, model construction + `model_dump_json`) against the msgspec
structs generated from the same models (`soccer.kernel.fastcodec.codec`). Median of
`repeats` timed calls after a warm-up, in microseconds, in this process (no I/O).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

from soccer.kernel.fastcodec import codec
from soccer.kernel.messages import (
    Cmd,
    CmdBatch,
    Command,
    DetectedBall,
    DetectedRobot,
    DetectionFrame,
    Pose2D,
    Telemetry,
)


def _us(f: Callable[[], Any], repeats: int) -> float:
    for _ in range(min(50, repeats)):
        f()
    xs = []
    for _ in range(repeats):
        a = time.perf_counter()
        f()
        xs.append(time.perf_counter() - a)
    return statistics.median(xs) * 1e6


def run(robots: int = 22, repeats: int = 2000) -> dict[str, float]:
    t = time.time()
    rows = [(i, 0.1 * i, -0.2 * i, 0.01 * i, 0.99) for i in range(robots)]
    F, B, T = codec(DetectionFrame), codec(CmdBatch), codec(Telemetry)
    R, Bl, C = codec(DetectedRobot).struct, codec(DetectedBall).struct, codec(Cmd).struct
    P2, Cm = codec(Pose2D).struct, codec(Command).struct

    def frame_model() -> DetectionFrame:
        return DetectionFrame(camera=0, frame=7, t_capture=t, t_sent=t, robots=[
            DetectedRobot(robot_id=i, x=x, y=y, theta=th, confidence=c) for i, x, y, th, c in rows
        ], ball=DetectedBall(x=1.0, y=2.0))

    def frame_struct() -> Any:
        return F.struct(camera=0, frame=7, t_capture=t, t_sent=t, robots=[
            R(robot_id=i, x=x, y=y, theta=th, confidence=c) for i, x, y, th, c in rows
        ], ball=Bl(x=1.0, y=2.0))

    cmd = dict(seq=5, omega_left=1.25, omega_right=-2.5, v=0.3, omega=0.1, t_issue=t,
               t_capture=t - 0.15, stop=False)

    def batch_model() -> CmdBatch:
        return CmdBatch(instance="x", t_issue=t,
                        cmds=[Cmd(robot_id=i, **cmd) for i in range(robots)])  # type: ignore[arg-type]

    def batch_struct() -> Any:
        return B.struct(instance="x", t_issue=t, cmds=[C(robot_id=i, **cmd) for i in range(robots)])

    p = dict(x=0.5, y=0.25, theta=0.1)
    w = dict(v=0.3, omega=0.1, omega_left=1.25, omega_right=-2.5)

    def tel_models() -> list[bytes]:
        return [Telemetry(robot_id=i, t=t, state="tracking", controller="pfc-delay",
                          measured=Pose2D(**p), predicted=Pose2D(**p), reference=Pose2D(**p),
                          delay=0.15, command=Command(**w)).model_dump_json().encode()
                for i in range(robots)]

    def tel_structs() -> list[bytes]:
        return [T.encode(T.struct(robot_id=i, t=t, state="tracking", controller="pfc-delay",
                                  measured=P2(**p), predicted=P2(**p), reference=P2(**p),
                                  delay=0.15, command=Cm(**w)))
                for i in range(robots)]

    raw_f, raw_b = F.encode(frame_struct()), B.encode(batch_struct())
    return {
        "robots": robots,
        "frame_bytes": len(raw_f),
        "batch_bytes": len(raw_b),
        "frame_decode_pydantic_us": _us(lambda: DetectionFrame.model_validate_json(raw_f), repeats),
        "frame_decode_msgspec_us": _us(lambda: F.decode(raw_f), repeats),
        "frame_encode_pydantic_us": _us(lambda: frame_model().model_dump_json(), repeats),
        "frame_encode_msgspec_us": _us(lambda: F.encode(frame_struct()), repeats),
        "batch_encode_pydantic_us": _us(lambda: batch_model().model_dump_json(), repeats),
        "batch_encode_msgspec_us": _us(lambda: B.encode(batch_struct()), repeats),
        "batch_decode_pydantic_us": _us(lambda: CmdBatch.model_validate_json(raw_b), repeats),
        "batch_decode_msgspec_us": _us(lambda: B.decode(raw_b), repeats),
        "telemetry_encode_pydantic_us": _us(tel_models, max(50, repeats // 10)),
        "telemetry_encode_msgspec_us": _us(tel_structs, max(50, repeats // 10)),
    }


def print_table(r: dict[str, float]) -> None:
    n = r["robots"]
    print(f"{n} robots; frame {r['frame_bytes']} B, batch {r['batch_bytes']} B; median us")
    print(f"{'':34s} {'pydantic':>9s} {'msgspec':>9s} {'ratio':>6s}")
    for name, key in (("DetectionFrame decode (control)", "frame_decode"),
                      ("DetectionFrame encode (vision)", "frame_encode"),
                      ("CmdBatch encode (control)", "batch_encode"),
                      ("CmdBatch decode (radio)", "batch_decode"),
                      (f"{n} x Telemetry encode (outbox)", "telemetry_encode")):
        a, b = r[f"{key}_pydantic_us"], r[f"{key}_msgspec_us"]
        print(f"{name:34s} {a:9.1f} {b:9.1f} {a / b:6.1f}")
