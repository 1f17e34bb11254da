import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from soccer.kernel.messages import (
    MESSAGE_TYPES,
    Cmd,
    Command,
    Goal,
    MessageError,
    Pose,
    Pose2D,
    Telemetry,
    decode,
    encode,
    json_schemas,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64, min_value=-1e6, max_value=1e6)


@given(
    rid=st.integers(0, 31),
    x=finite,
    y=finite,
    th=st.floats(-math.pi, math.pi),
    tc=st.floats(0, 2e9),
    conf=st.floats(0, 1),
)
def test_pose_round_trip(rid, x, y, th, tc, conf):
    p = Pose(
        robot_id=rid,
        x=x,
        y=y,
        theta=th,
        t_capture=tc,
        t_sent=tc,
        camera=0,
        frame=3,
        confidence=conf,
    )
    assert decode(Pose, encode(p)) == p


def test_cmd_round_trip_and_fields():
    c = Cmd(
        robot_id=3,
        seq=7,
        omega_left=1.0,
        omega_right=-2.0,
        v=0.1,
        omega=0.2,
        t_issue=10.0,
        t_capture=9.5,
    )
    assert decode(Cmd, encode(c)) == c
    for f in ("robot_id", "seq", "omega_left", "omega_right", "v", "omega", "t_issue", "t_capture"):
        assert f in c.model_dump()


def test_telemetry_round_trip():
    z = Command(v=0, omega=0, omega_left=0, omega_right=0)
    t = Telemetry(
        robot_id=1,
        t=5.0,
        state="tracking",
        controller="pfc-delay",
        measured=Pose2D(x=1, y=2, theta=0.1),
        command=z,
        delay=0.15,
    )
    assert decode(Telemetry, encode(t)) == t


@pytest.mark.parametrize(
    "payload, needle",
    [
        (b'{"robot_id": 40, "x": 0, "y": 0, "theta": 0}', "robot_id"),
        (b'{"robot_id": 1, "x": NaN, "y": 0, "theta": 0}', "x"),
        (b'{"robot_id": 1, "x": 0, "y": 0, "theta": 0, "bogus": 1}', "bogus"),
        (b'{"robot_id": 1, "x": 0, "y": 0, "theta": 0, "controller": "magic"}', "controller"),
        (b"not json", "Goal"),
    ],
)
def test_goal_rejects_bad_input_with_reason(payload, needle):
    with pytest.raises(MessageError) as e:
        decode(Goal, payload)
    assert needle in str(e.value)


def test_infinite_rejected_on_construction():
    with pytest.raises(ValueError):
        Goal(robot_id=1, x=float("inf"), y=0, theta=0)


def test_schemas_cover_every_message():
    s = json_schemas()
    assert set(s) == set(MESSAGE_TYPES)
    assert "robot_id" in s["pose"]["properties"]
