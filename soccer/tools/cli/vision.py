"""`soccer-host vision ...` (service and calibration tools) and `bench vision`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import NoReturn

import typer

from soccer.tools.cli.options import duration_option, service_command


def _fail(msg: str) -> NoReturn:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(2)


def register(app: typer.Typer, bench: typer.Typer) -> None:
    vision = typer.Typer(
        help="Vision service (no subcommand) and its calibration tools.",
        invoke_without_command=True,
    )
    app.add_typer(vision, name="vision")
    from soccer.tools.cli import vision_detect

    vision_detect.register(vision)

    from soccer.vision.service import VisionSettings

    @service_command(vision.callback(invoke_without_command=True), VisionSettings, "vision",
                     skip=("instance",),  # the camera id is its instance
                     extra=[duration_option()], subcommands=True)
    def service(settings: VisionSettings, duration: float | None) -> None:
        """Run the vision service (when no subcommand is given)."""
        from soccer.vision import service as svc

        svc.main(settings, duration_s=duration)

    vision.command("calibrate-intrinsics")(calibrate_intrinsics)
    vision.command("calibrate-field")(calibrate_field)
    vision.command("calibrate-colors")(calibrate_colors)
    bench.command("vision")(bench_vision)
    bench.command("vision-passes")(bench_vision_passes)
    bench.command("vision-live")(bench_vision_live)


def _csv_rows(path: Path) -> list[list[str]]:
    rows = []
    for ln in path.read_text().splitlines():
        if not ln.strip() or ln.lstrip().startswith("#"):
            continue
        r = [v.strip() for v in ln.split(",")]
        if r[0].lower() in ("class", "name", "u"):
            continue  # a header
        rows.append(r)
    return rows


def _is_click(row: list[str]) -> bool:
    """'u,v,class' (two numbers, a name) rather than 'class,b,g,r'."""
    try:
        float(row[0]), float(row[1])
    except (ValueError, IndexError):
        return False
    return len(row) == 3 and not row[2].replace(".", "", 1).isdigit()


def _lut_from_clicks(clicks, rows, image, mask, radius, bits):  # noqa: ANN001, ANN202
    import cv2

    from soccer.vision.lut import LutError, build_lut_clusters, samples_from_clicks

    if len(clicks) != len(rows):
        raise LutError("a samples file holds either clicks 'u,v,class' or colours "
                       "'class,b,g,r', not both")
    if len(image) != 1 or mask:
        raise LutError("clicks need exactly one --image (the clicked frame) and no --mask")
    img = cv2.imread(str(image[0]), cv2.IMREAD_COLOR)
    if img is None:
        raise LutError(f"cannot read image {image[0]}")
    parsed = []
    for n, (u, v, name) in enumerate(clicks, 1):
        try:
            parsed.append((float(u), float(v), name))
        except ValueError:
            raise LutError(f"click {n}: u, v must be numbers") from None
    return build_lut_clusters(samples_from_clicks(img, parsed, radius), bits=bits)


def _lut_from_samples(rows, image, mask, bits, gains):  # noqa: ANN001, ANN202
    import cv2
    import numpy as np

    from soccer.vision import marker
    from soccer.vision.lut import LutError, build_lut, marker_samples

    names = list(marker.CLASS_NAMES)
    groups: dict[int, list[np.ndarray]] = {}
    if len(image) != len(mask):
        raise LutError("give one --mask per --image")
    for r in rows:
        name, *bgr = r
        k = int(name) if name.isdigit() else names.index(name)
        groups.setdefault(k, []).append(np.array([float(v) for v in bgr[:3]]))
    for ip, mp in zip(image, mask, strict=True):
        im = cv2.imread(str(ip), cv2.IMREAD_COLOR)
        mk = cv2.imread(str(mp), cv2.IMREAD_GRAYSCALE)
        if im is None or mk is None or im.shape[:2] != mk.shape:
            raise LutError(f"cannot use {ip} with mask {mp} (unreadable or sizes differ)")
        for k in np.unique(mk):
            if k < len(names):
                groups.setdefault(int(k), []).extend(im[mk == k].astype(float))
    if groups:
        cls = {k: np.array(v) for k, v in groups.items() if k != marker.NONE}
        bg = [np.array(groups[marker.NONE])] if marker.NONE in groups else []
        return build_lut(cls, bg, bits=bits)
    c, b = marker_samples(gains)
    return build_lut(c, b, bits=bits)


def _lens_from_lines(path: Path, w: int, h: int):  # noqa: ANN202
    import numpy as np

    from soccer.vision.calib import distortion_from_lines

    groups: dict[str, list[list[float]]] = {}
    for r in _csv_rows(path):
        if len(r) != 3:
            raise ValueError(f"{path}: rows must be 'line,u,v', got {','.join(r)}")
        groups.setdefault(r[0], []).append([float(r[1]), float(r[2])])
    res = distortion_from_lines([np.array(v) for v in groups.values()], w, h)
    typer.echo(f"lens from {len(groups)} lines: k1={res.model.dist_coeffs[0]:.5f} "
               f"k2={res.model.dist_coeffs[1]:.5f}; line residual {res.rms_before_px:.2f} -> "
               f"{res.rms_after_px:.2f} px")
    return res.model


def calibrate_intrinsics(
    images: list[Path] = typer.Argument(..., help="photos of the pattern (or folders)"),
    pattern: str = typer.Option(..., help="chessboard:9x6 | acircles:4x11 | circles:CxR"),
    out: Path = typer.Option(..., "--out", help="calibration JSON to write"),
    spacing: float = typer.Option(1.0, help="square size / circle spacing (any unit)"),
) -> None:
    """Camera matrix and distortion from photos of a chessboard or circle grid."""
    import cv2
    import numpy as np

    from soccer.vision.calib import Pattern, calibrate_intrinsics
    from soccer.vision.geometry import CalibrationError
    from soccer.vision.sources import IMAGE_SUFFIXES

    files: list[Path] = []
    for p in images:
        if p.is_dir():
            files += sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        else:
            files.append(p)
    ims = []
    for f in files:
        im = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if im is None:
            _fail(f"cannot read image {f}")
        ims.append(np.asarray(im, np.uint8))
    try:
        res = calibrate_intrinsics(ims, Pattern.parse(pattern, spacing))
    except CalibrationError as exc:
        _fail(str(exc))
        return
    res.model.save(out)
    m = res.model
    typer.echo(f"pattern found in {len(res.used)}/{len(files)} images; "
               f"RMS reprojection error {m.rms:.4f} px")
    typer.echo(f"fx={m.camera_matrix[0, 0]:.2f} fy={m.camera_matrix[1, 1]:.2f} "
               f"cx={m.camera_matrix[0, 2]:.2f} cy={m.camera_matrix[1, 2]:.2f} "
               f"dist={[round(float(v), 5) for v in m.dist_coeffs]}")
    typer.echo(f"wrote {out}")


def calibrate_field(
    out: Path = typer.Option(..., "--out", help="calibration JSON to write"),
    intrinsics: Path | None = typer.Option(None, help="JSON from calibrate-intrinsics"),
    point: list[str] = typer.Option([], "--point", help="'u,v,x,y': pixel and field metres"),
    points: Path | None = typer.Option(None, help="JSON \\[\\[u, v, x, y], ...] or CSV rows"),
    size: str | None = typer.Option(None, help="WxH without intrinsics (ideal lens)"),
    virtual: bool = typer.Option(False, help="write the ideal virtual camera for --size"),
    height: float = typer.Option(0.07, help="height of the measured points above the "
                                 "carpet, m (0.07: the robots' top plates; 0: lines)"),
    line_points: Path | None = typer.Option(
        None, help="CSV 'line,u,v': points clicked along straight field lines; without "
        "--intrinsics the lens distortion is fitted to straighten them"),
) -> None:
    """Pixel -> field homography from four or more known field points."""
    import numpy as np

    from soccer.vision.calib import calibrate_field as fit
    from soccer.vision.geometry import CalibrationError, CameraModel

    try:
        if virtual or intrinsics is None:
            if not size:
                _fail("give --intrinsics FILE or --size WxH")
                return
            w, h = (int(v) for v in size.lower().split("x"))
            base = CameraModel.virtual(w, h)
            if virtual:
                base.save(out)
                typer.echo(f"wrote the virtual {w}x{h} camera to {out}")
                return
            base = CameraModel(w, h)
            if line_points is not None:
                base = _lens_from_lines(line_points, w, h)
        else:
            base = CameraModel.load(intrinsics, require_field=False)
        rows = [[float(v) for v in p.split(",")] for p in point]
        if points is not None:
            text = points.read_text()
            try:
                rows += [[float(v) for v in r] for r in json.loads(text)]
            except json.JSONDecodeError:
                rows += [[float(v) for v in ln.split(",")] for ln in text.splitlines()
                         if ln.strip() and not ln.lstrip().startswith("#")]
        arr = np.array(rows, float).reshape(-1, 4)
        model, rms = fit(base, arr[:, :2], arr[:, 2:])
        model = model.with_homography(model.homography, height)  # type: ignore[arg-type]
    except (CalibrationError, ValueError, OSError) as exc:
        _fail(str(exc))
        return
    model.save(out)
    typer.echo(f"homography from {len(arr)} points; RMS field error {rms * 1e3:.2f} mm")
    typer.echo(f"wrote {out}")


def calibrate_colors(
    out: Path = typer.Option(..., "--out", help="colour table .npz to write"),
    samples: Path | None = typer.Option(
        None, help="CSV of clicks 'u,v,class' on --image (class: ball, yellow, blue, green, "
        "pink, field, line, other), or of colours 'class,b,g,r'"),
    image: list[Path] = typer.Option([], "--image", help="the clicked frame, or a frame "
                                     "with a --mask (repeatable)"),
    mask: list[Path] = typer.Option([], "--mask", help="PNG of class indices, 255 = skip"),
    click_radius: int = typer.Option(3, help="px: the disc sampled around each click"),
    bits: int = typer.Option(6, help="bits per channel of the table"),
    gain_min: float = typer.Option(0.65, help="darkest lighting (marker-derived table)"),
    gain_max: float = typer.Option(1.15, help="brightest lighting (marker-derived table)"),
) -> None:
    """Build the colour lookup table (from clicks, samples, masks or the marker)."""
    import numpy as np

    from soccer.vision import marker
    from soccer.vision.lut import LutError

    names = list(marker.CLASS_NAMES)
    try:
        rows = _csv_rows(samples) if samples is not None else []
        clicks = [r for r in rows if _is_click(r)]
        if clicks:
            lut = _lut_from_clicks(clicks, rows, image, mask, click_radius, bits)
        else:
            lut = _lut_from_samples(rows, image, mask, bits, (gain_min, gain_max))
    except (OSError, ValueError) as exc:  # LutError is a ValueError
        _fail(str(exc) if isinstance(exc, LutError) else f"bad samples: {exc}")
    lut.save(out)
    counts = np.bincount(lut.table, minlength=len(names))
    typer.echo("table cells per class: " + ", ".join(
        f"{n}={int(c)}" for n, c in zip(names, counts, strict=True)))
    typer.echo(f"wrote {out}")


def bench_vision(
    frames: int = typer.Option(200, help="frames timed per resolution"),
    accuracy_frames: int = typer.Option(1000, help="frames scored for accuracy (0 = skip)"),
    seed: int = typer.Option(1),
    json_path: Path | None = typer.Option(None, "--json", help="also write results here"),
) -> None:
    """Detection ms/frame (LUT vs naive HSV, single-threaded) and accuracy."""
    from soccer.tools.bench.vision import run

    res = run(frames, accuracy_frames, seed)
    for t in res["timing"]:  # type: ignore[attr-defined]
        typer.echo(
            f"{t['width']}x{t['height']} ({t['px_per_m']:.0f} px/m, {t['frames']} frames, "
            f"1 thread): LUT {t['lut_ms_median']:.2f} ms median "
            f"(p95 {t['lut_ms_p95']:.2f}), naive HSV {t['naive_ms_median']:.2f} ms "
            f"(p95 {t['naive_ms_p95']:.2f}), speedup {t['speedup']:.1f}x; thread CPU "
            f"LUT {t['lut_cpu_ms_median']:.2f} ms, naive {t['naive_cpu_ms_median']:.2f} ms "
            f"({t['speedup_cpu']:.1f}x); "
            f"robots/frame LUT {t['lut_robots_per_frame']:.2f} "
            f"naive {t['naive_robots_per_frame']:.2f}"
        )
    for key in [k for k in res if k.startswith("accuracy_")]:
        if key in res:
            typer.echo(f"{key}: " + json.dumps(res[key]))
    if json_path is not None:
        json_path.write_text(json.dumps(res, indent=2))
        typer.echo(f"wrote {json_path}")


def bench_vision_passes(
    scenario: str = typer.Option("dim_blur_tilted", help="ideal | pose_noise | tilted | "
                                 "dim | blur | dim_blur_tilted | ssl2010"),
    frames: int = typer.Option(400, min=1, help="frames scored"),
    seed: int | None = typer.Option(None, help="default: the one `bench vision` uses"),
) -> None:
    """Accuracy without and with the detector's second pass, on the same frames."""
    from soccer.tools.bench.vision import EXTRA_SCENARIOS, SCENARIOS, second_pass

    names = [*EXTRA_SCENARIOS, *SCENARIOS]
    if scenario not in names:
        _fail(f"unknown scenario {scenario!r}: {', '.join(names)}")
    for name, s in second_pass(frames, scenario, seed).items():
        typer.echo(json.dumps({"scenario": scenario, "second_pass": name == "with",
                               **{k: round(v, 3) for k, v in s.items()}}))


def bench_vision_live(
    robots: int = typer.Option(22, help="simulated robots"),
    seconds: float = typer.Option(10.0, help="measurement window"),
    delay_ms: float = typer.Option(150.0, help="simulated sensor delay"),
    noise_mm: float = typer.Option(2.0, help="simbot pose noise, mm"),
    noise_deg: float = typer.Option(0.57, help="simbot heading noise, deg"),
    fps: float = typer.Option(60.0, help="camera frame rate"),
    json_path: Path | None = typer.Option(None, "--json", help="also write results here"),
    pattern: str = typer.Option("project", help="marker pattern: project | ssl2010"),
) -> None:
    """End to end: simbot camera -> vision poses; added latency and accuracy vs truth."""
    from soccer.tools.bench.vision_live import run_live

    res = run_live(robots, seconds, delay_ms, noise_mm, noise_deg, fps, pattern=pattern)
    typer.echo(json.dumps(res, indent=2))
    if json_path is not None:
        json_path.write_text(json.dumps(res, indent=2))
