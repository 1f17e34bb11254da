"""The fast codecs (`fastcodec.codec`, msgspec structs generated from the models) accept,
reject and write exactly what the pydantic models do, for every message type."""

from __future__ import annotations

import json
import types
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from soccer.kernel.fastcodec import codec
from soccer.kernel.messages import (
    MESSAGE_TYPES,
    Cmd,
    CmdBatch,
    DetectionFrame,
    Message,
    MessageError,
    decode,
    encode,
)


def _value(tp: Any, depth: int = 0) -> st.SearchStrategy[Any]:
    """JSON values for a field's annotation: valid ones and ones just out of its bounds."""
    origin = get_origin(tp)
    if origin is Annotated:
        return _value(get_args(tp)[0], depth)
    if origin in (Union, types.UnionType):
        return st.one_of(*[_value(a, depth) for a in get_args(tp)])
    if origin is Literal:
        return st.sampled_from([*get_args(tp), "bogus"])
    if origin is list:
        return st.lists(_value(get_args(tp)[0], depth + 1), max_size=34 if depth == 0 else 3)
    if origin is dict:
        k, v = get_args(tp)
        return st.dictionaries(_value(k, depth + 1), _value(v, depth + 1), max_size=4)
    if tp is type(None):
        return st.none()
    if tp is bool:
        return st.booleans()
    if tp is int:
        return st.integers(-2, 40) | st.integers(0, 2**60)
    if tp is float:
        return (st.floats(allow_nan=False, allow_infinity=False) | st.floats(-3.0, 3.0)
                | st.integers(-3, 3))
    if tp is str:
        return st.text(max_size=8) | st.text(min_size=490, max_size=510)
    if isinstance(tp, type) and issubclass(tp, Message):
        return _document(tp, depth + 1)
    raise TypeError(tp)


def _document(cls: type[Message], depth: int = 0) -> st.SearchStrategy[dict[str, Any]]:
    fields = {n: _value(f.annotation, depth) for n, f in cls.model_fields.items()}
    base = st.fixed_dictionaries(fields)
    # sometimes a required field missing or an unknown one added
    return st.one_of(
        base, base,
        base.map(lambda d: {k: v for k, v in list(d.items())[1:]}),
        base.map(lambda d: {**d, "unknown": 1}),
    )


def _models() -> list[type[Message]]:
    return list(MESSAGE_TYPES.values())


@pytest.mark.parametrize("cls", _models(), ids=lambda c: c.__name__)
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_fast_codec_agrees_with_the_model(cls: type[Message], data: st.DataObject) -> None:
    doc = data.draw(_document(cls))
    raw = json.dumps(doc).encode()
    fast = codec(cls)
    try:
        want = decode(cls, raw)
    except MessageError:
        with pytest.raises(MessageError):
            fast.decode(raw)
        return
    got = fast.decode(raw)
    assert fast.model(got) == want
    # the same JSON: same keys in the same order, same values
    assert list(json.loads(fast.encode(got))) == list(json.loads(encode(want)))
    assert json.loads(fast.encode(got)) == json.loads(encode(want))
    assert decode(cls, fast.encode(got)) == want


def test_a_field_with_a_default_factory_left_out_gets_its_default() -> None:
    """RadioStats without `link_errors` (a `default_factory` field): the fast codec fills
    in {} as the model does (it took pydantic's Undefined and could not encode it)."""
    from soccer.kernel.messages import RadioStats

    raw = json.dumps({"t": 1.0, "link": "udp", "packets_sent": 0, "packets_received": 0,
                      "corrupt": 0, "robots": []}).encode()
    got = codec(RadioStats).decode(raw)
    assert got.link_errors == {}
    assert json.loads(codec(RadioStats).encode(got)) == json.loads(encode(decode(RadioStats, raw)))


def test_bad_payloads_get_a_clear_error() -> None:
    for raw in (b"", b"{", b"[]", b'{"camera": -1}', b"\xff\xfe"):
        with pytest.raises(MessageError, match="invalid DetectionFrame"):
            codec(DetectionFrame).decode(raw)
    too_many = {"instance": "a", "t_issue": 1.0, "cmds": [
        json.loads(encode(Cmd(robot_id=0, seq=0, omega_left=0, omega_right=0, v=0, omega=0,
                              t_issue=1.0, t_capture=None)))
    ] * 33}
    with pytest.raises(MessageError, match="invalid CmdBatch"):
        codec(CmdBatch).decode(json.dumps(too_many))
    with pytest.raises(MessageError):  # 1e999 is not a finite number
        codec(Cmd).decode(b'{"robot_id":0,"seq":0,"omega_left":1e999,"omega_right":0,"v":0,'
                          b'"omega":0,"t_issue":1,"t_capture":null}')


def test_a_frame_stands_for_its_poses() -> None:
    f = decode(DetectionFrame, json.dumps({
        "camera": 1, "frame": 9, "t_capture": 10.0, "t_sent": 10.01,
        "robots": [{"robot_id": 3, "x": 1.0, "y": 2.0, "theta": 0.5, "confidence": 0.9}],
        "ball": {"x": 0.1, "y": 0.2},
    }))
    (p,) = f.poses()
    assert (p.robot_id, p.x, p.y, p.theta, p.t_capture, p.t_sent, p.camera, p.frame,
            p.confidence) == (3, 1.0, 2.0, 0.5, 10.0, 10.01, 1, 9, 0.9)
