"""The colour-calibration page (issue 16.1): click samples on a frame, uploaded or live.

Clicking happens in the browser (soccer/web/static/calibrate.js), and the page writes the
`u,v,class` CSV that `soccer-host vision calibrate-colors --image FRAME --samples
SAMPLES.csv` turns into the colour table (docs/vision.md, "Pixels to classes"). The frame
is either a file the user opens (it never leaves the browser) or the latest frame of a
running vision service: `GET /api/vision/{camera}/frame` asks vision's
`soccer/vision/{camera}/snapshot` queryable over Zenoh (docs/topics.md) and returns the
PNG, lossless, so the downloaded frame gives calibrate-colors the very pixels clicked.
The web service imports no other service (docs/architecture.md §1): the frame comes as
bytes over Zenoh and is checked here (a PNG, of bounded size, with a valid header).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException
from fastapi import Path as PathParam
from fastapi.params import Depends
from fastapi.responses import FileResponse, Response

from soccer.web.frames import LiveFrame

STATIC = Path(__file__).parent / "static"
MAX_CAMERA = 63
"""Camera ids the API accepts (vision instances, one per camera)."""

router = APIRouter()


@router.get("/calibrate", include_in_schema=False)
def calibrate_page() -> FileResponse:
    return FileResponse(STATIC / "calibrate.html")


def frame_router(
    snapshot: Callable[[int], LiveFrame | str], auth: Sequence[Depends],
    responses: dict[int | str, dict[str, Any]],
) -> APIRouter:
    """`GET /api/vision/{camera}/frame`: `snapshot(camera)` gives the frame or the reason
    there is none (a 404 naming it). `auth`: the API's token dependency."""
    r = APIRouter()
    ok: dict[int | str, dict[str, Any]] = {
        200: {"content": {"image/png": {}}, "description": "the latest frame, PNG"}}

    @r.get("/api/vision/{camera}/frame", dependencies=list(auth), tags=["vision"],
           response_class=Response, responses={**ok, **responses})
    def get_live_frame(camera: Annotated[int, PathParam(ge=0, le=MAX_CAMERA)]) -> Response:
        """The latest frame of camera `camera` from its vision service (PNG, as captured:
        top-left pixel centre = (0, 0)), for clicking colour samples on /calibrate.
        Headers: `X-Frame` (frame number), `X-Capture-Time` (t_capture, s)."""
        got = snapshot(camera)
        if isinstance(got, str):
            raise HTTPException(404, f"no live frame from camera {camera}: {got}")
        h = got.header
        return Response(got.png, media_type="image/png", headers={
            "Cache-Control": "no-store", "X-Frame": str(h.frame),
            "X-Capture-Time": repr(float(h.t_capture)),
            "Content-Disposition": f'inline; filename="camera{camera}-frame{h.frame}.png"'})

    return r
