"""`soccer-host vision detect IMAGE ...`: what one image shows, as JSON and an overlay."""

from __future__ import annotations

import json
from pathlib import Path
from typing import NoReturn

import typer


def _fail(msg: str) -> NoReturn:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(2)


def register(vision: typer.Typer) -> None:
    @vision.command("detect")
    def detect(
        image: Path = typer.Argument(..., help="one image (PNG, JPEG, ...)"),
        json_out: Path = typer.Option(..., "--json",
                                      help="write the detections here ('-' = stdout)"),
        calibration: Path | None = typer.Option(None, help="camera JSON (default: the ideal "
                                                "virtual camera for the image size)"),
        colors: Path | None = typer.Option(None, help="colour table .npz (calibrate-colors); "
                                           "default: the marker-derived, light-following one"),
        pattern: str = typer.Option("project", help="project | ssl2010 | pattern JSON file"),
        overlay: Path | None = typer.Option(None, help="also write the image with detections"),
        on_field: bool = typer.Option(True, "--on-field/--anywhere",
                                      help="a ball must lie on the field (with a calibration)"),
    ) -> None:
        """Detect robots (with or without id) and the ball in one image; print JSON."""
        import cv2
        import numpy as np

        from soccer.kernel.field import FIELD
        from soccer.vision.detect import ColorDetector
        from soccer.vision.geometry import CalibrationError, CameraModel
        from soccer.vision.lut import ColorLut, GainAdaptiveLut, LutError
        from soccer.vision.marker import PatternError, load_pattern
        from soccer.vision.report import detections_json, draw_overlay

        try:
            raw = np.fromfile(image, np.uint8)
        except OSError as exc:
            _fail(f"cannot read image {image}: {exc.strerror or exc}")
        img = cv2.imdecode(raw, cv2.IMREAD_COLOR) if raw.size else None
        if img is None:
            _fail(f"cannot read image {image}: not an image OpenCV can decode")
        img = np.asarray(img, dtype=np.uint8)  # (IMREAD_COLOR decodes to 8 bits: no copy)
        h, w = img.shape[:2]
        try:
            spec = load_pattern(pattern)
            model = (CameraModel.load(calibration) if calibration is not None
                     else CameraModel.virtual(w, h))
            lut = ColorLut.load(colors) if colors is not None else GainAdaptiveLut()
        except (PatternError, CalibrationError, LutError) as exc:
            _fail(str(exc))
        if (model.width, model.height) != (w, h):
            _fail(f"image is {w}x{h}, calibration is {model.width}x{model.height}")
        fld = FIELD if (on_field and calibration is not None) else None
        det = ColorDetector(model, lut, pattern=spec, fld=fld).detect(img)
        report = {"image": str(image), "size": [w, h], "pattern": spec.name,
                  **detections_json(det, spec)}
        text = json.dumps(report, indent=2)
        if str(json_out) == "-":
            typer.echo(text)
        else:
            json_out.write_text(text + "\n")
            n_id = sum(r["id"] is not None for r in report["robots"])
            typer.echo(f"{n_id} robots with id, {len(report['robots']) - n_id} without, "
                       f"ball {'found' if report['ball'] else 'not found'}; wrote {json_out}")
        if overlay is not None:
            if not cv2.imwrite(str(overlay), draw_overlay(img, report, model, spec)):
                _fail(f"cannot write overlay {overlay}")
