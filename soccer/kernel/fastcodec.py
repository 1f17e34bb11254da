"""Fast codecs derived from the one schema module (soccer/kernel/messages.py).

`codec(cls)` builds, once per message type, a msgspec struct with the model's fields in the
same order, the same defaults and bounds, unknown fields rejected (`struct_of`: generated, so
it cannot drift from the model), and a JSON decoder/encoder of it. The hot path (a camera's
`DetectionFrame` in, a tick's `CmdBatch` out, telemetry) uses these; everything else the
models' `encode` / `decode`. Same JSON both ways (tests/kernel/test_codecs.py).
"""

from __future__ import annotations

import functools
import types
from typing import Annotated, Any, Generic, Literal, TypeVar, Union, get_args, get_origin

import annotated_types as at
import msgspec
from pydantic.fields import FieldInfo

from soccer.kernel.messages import Message, MessageError, encode

M = TypeVar("M", bound=Message)

_BOUNDS = {at.Ge: "ge", at.Gt: "gt", at.Le: "le", at.Lt: "lt",
           at.MaxLen: "max_length", at.MinLen: "min_length"}


def _meta(metadata: list[Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for m in metadata:
        if isinstance(m, FieldInfo):
            out.update(_meta(m.metadata))
        elif type(m) in _BOUNDS:
            name = _BOUNDS[type(m)]
            out[name] = getattr(m, name)
    return out


def _struct_type(tp: Any, metadata: list[Any]) -> Any:
    """The msgspec type of a model field's annotation with its pydantic bounds."""
    origin = get_origin(tp)
    if origin is Annotated:
        base, *extra = get_args(tp)
        return _struct_type(base, [*extra, *metadata])
    if origin in (Union, types.UnionType):  # bounds apply to the non-None members
        args = [a if a is type(None) else _struct_type(a, metadata) for a in get_args(tp)]
        return functools.reduce(lambda a, b: a | b, args)
    if origin is list:
        (item,) = get_args(tp)
        tp = list[_struct_type(item, [])]  # type: ignore[misc]
    elif origin is dict:
        k, v = get_args(tp)
        tp = dict[_struct_type(k, []), _struct_type(v, [])]  # type: ignore[misc]
    elif isinstance(tp, type) and issubclass(tp, Message):
        tp = struct_of(tp)
    elif origin is not Literal and tp not in (int, float, bool, str, type(None)):
        raise TypeError(f"no msgspec type for {tp!r}")
    bounds = _meta(metadata)
    return Annotated[tp, msgspec.Meta(**bounds)] if bounds else tp


@functools.cache
def struct_of(cls: type[Message]) -> type[msgspec.Struct]:
    """The msgspec struct of a model: same fields in the same order, same defaults and
    bounds, unknown fields rejected (generated, so it cannot drift from the model)."""
    fields: list[tuple[str, Any, Any]] = []
    for name, f in cls.model_fields.items():
        tp = _struct_type(f.annotation, list(f.metadata))
        if f.is_required():
            fields.append((name, tp))  # type: ignore[arg-type]
        elif f.default_factory is not None:  # (its `default` is pydantic's Undefined)
            fields.append((name, tp, msgspec.field(default_factory=f.default_factory)))  # type: ignore[arg-type]
        else:
            fields.append((name, tp, f.default))
    return msgspec.defstruct(
        cls.__name__, fields, kw_only=True, forbid_unknown_fields=True, module=__name__,
        gc=False,  # no reference cycles: keep the hot path's many small structs out of the GC
    )


class Codec(Generic[M]):
    """JSON codec of one message type through its generated struct (`struct_of`).

    `decode` validates like the model (ranges, unknown fields, non-finite numbers are out
    of range for JSON) and returns the struct; `encode` writes a struct (or a model) as
    the same JSON the model writes. Structs are built unvalidated: build them from values
    the caller owns (a loop's finite outputs), decode what comes from outside."""

    def __init__(self, cls: type[M]) -> None:
        self.cls = cls
        self.struct: type[msgspec.Struct] = struct_of(cls)
        self._dec = msgspec.json.Decoder(self.struct, strict=False)
        self._enc = msgspec.json.Encoder()

    def decode(self, payload: bytes | bytearray | memoryview | str) -> Any:
        try:
            return self._dec.decode(payload)
        except (msgspec.ValidationError, msgspec.DecodeError) as exc:
            raise MessageError(f"invalid {self.cls.__name__}: {exc}") from None

    def encode(self, obj: msgspec.Struct | Message) -> bytes:
        if isinstance(obj, Message):
            return encode(obj)
        return self._enc.encode(obj)

    def model(self, obj: msgspec.Struct) -> M:
        """The pydantic model of a decoded struct (validated again; off the hot path)."""
        return self.cls.model_validate(msgspec.to_builtins(obj))


@functools.cache
def codec(cls: type[M]) -> Codec[M]:
    return Codec(cls)
