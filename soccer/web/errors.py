"""Error bodies that are small and always encodable (docs/web.md "Bad input").

A 422 names the field (`loc`), the reason (`msg`) and the error `type`, for at most
MAX_ERRORS errors; it never echoes the input, so a 10 MB string gives a few hundred
bytes, and text that UTF-8 cannot carry (lone surrogates) is shown escaped instead of
turning the reply into a 500. A body that is not JSON is a 400.
"""

from __future__ import annotations

import math
from typing import Any

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

MAX_ERRORS = 10
MAX_TEXT = 120  # characters of any one string in an error body


def clip(v: Any) -> Any:
    """A JSON-safe, short rendering of one value of an error's `loc`/`msg`."""
    if isinstance(v, bool) or v is None:
        return v
    if isinstance(v, int):
        return v if abs(v) < 2**53 else clip(str(v))
    if isinstance(v, float):
        return v if math.isfinite(v) else str(v)
    text = v if isinstance(v, str) else str(v)
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT] + "..."


def validation_body(errors: list[dict[str, Any]]) -> tuple[int, dict[str, Any]]:
    """(status, body) for a list of pydantic/FastAPI errors."""
    if any(e.get("type") == "json_invalid" for e in errors):
        return 400, {"detail": "the body is not valid JSON"}
    items = [{"loc": [clip(p) for p in e.get("loc", ())], "msg": clip(e.get("msg", "")),
              "type": clip(e.get("type", ""))} for e in errors[:MAX_ERRORS]]  # fmt: skip
    body: dict[str, Any] = {"detail": items}
    if len(errors) > MAX_ERRORS:
        body["more_errors"] = len(errors) - MAX_ERRORS
    return 422, body


async def on_validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
    status, body = validation_body(list(exc.errors()))
    return JSONResponse(body, status_code=status)


def bad_robot_id(raw: str) -> RequestValidationError:
    return RequestValidationError([{
        "type": "int_parsing", "loc": ("path", "robot_id"), "input": raw,
        "msg": "Input should be a plain decimal integer such as 7 "
               "(no leading zeros, '+' or fraction)",
    }])  # fmt: skip
