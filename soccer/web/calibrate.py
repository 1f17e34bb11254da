"""The colour-calibration page (issue 16.1): click samples on an uploaded frame.

Everything happens in the browser (soccer/web/static/calibrate.js): the frame never leaves
it, and the page writes the `u,v,class` CSV that
`soccer-host vision calibrate-colors --image FRAME --samples SAMPLES.csv` turns into the
colour table (docs/vision.md, "Pixels to classes"). The web service imports no other
service (docs/architecture.md §1), so this router only serves the page.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse

STATIC = Path(__file__).parent / "static"

router = APIRouter()


@router.get("/calibrate", include_in_schema=False)
def calibrate_page() -> FileResponse:
    return FileResponse(STATIC / "calibrate.html")
