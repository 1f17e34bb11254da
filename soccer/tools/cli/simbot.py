"""CLI: `soccer-host simbot ...` (and `soccer-host bench camera`)."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer, bench: typer.Typer) -> None:
    @app.command("simbot")
    def simbot(
        robots: int | None = typer.Option(None, "--robots", help="number of robots (ids 0..N-1)"),
        radio: str | None = typer.Option(
            None, "--radio", help="udp://127.0.0.1:PORT (listens there) or serial:///dev/pts/N"
        ),
        connect: list[str] = typer.Option([], "--connect", help="zenoh endpoint (repeatable)"),
        config: Path | None = typer.Option(None, "--config", help="TOML file ([simbot] table)"),
        start: str | None = typer.Option(None, "--start", help="'x,y,deg;x,y,deg' start poses"),
        ball: str | None = typer.Option(None, "--ball", help="'x,y' ball start, '' for none"),
        camera: bool | None = typer.Option(None, "--camera/--no-camera"),
        camera_fps: float | None = typer.Option(None, "--camera-fps"),
        width: int | None = typer.Option(None, "--width"),
        height: int | None = typer.Option(None, "--height"),
        delay_ms: float | None = typer.Option(None, "--delay-ms", help="sensor delay, ms"),
        noise_mm: float | None = typer.Option(None, "--noise-mm", help="drawn pose noise, mm"),
        noise_deg: float | None = typer.Option(None, "--noise-deg", help="heading noise, deg"),
        blur: float | None = typer.Option(None, "--blur", help="blur sigma, px"),
        pixel_noise: float | None = typer.Option(None, "--pixel-noise", help="grey-level std"),
        noise_mode: str | None = typer.Option(
            None, "--noise-mode", help="static (baked once, fast) or frame (fresh every frame)"
        ),
        seed: int | None = typer.Option(None, "--seed"),
        shm: bool | None = typer.Option(
            None, "--shm/--no-shm", help="publish frames from zenoh shared memory"
        ),
        watchdog_ms: float | None = typer.Option(None, "--watchdog-ms"),
        physics_hz: float | None = typer.Option(None, "--physics-hz"),
        slip: float | None = typer.Option(None, "--slip", help="wheel slip noise (per 1 ms)"),
        key_hex: str | None = typer.Option(None, "--key-hex", help="HMAC key (hex)"),
        faults: str | None = typer.Option(None, "--faults", help="robot-side link faults"),
        instance: str | None = typer.Option(None, "--instance"),
        duration: float | None = typer.Option(None, "--duration", help="stop after N seconds"),
    ) -> None:
        """Simulated robots (physics, firmware on the radio link) and the virtual camera."""
        from soccer.fabric.config import ConfigError, load_settings
        from soccer.simbot import service

        settings = load_settings(
            service.SimbotSettings, config, section="simbot", robots=robots, radio=radio,
            connect=connect, start=start, ball=ball, camera=camera, camera_fps=camera_fps,
            width=width, height=height, delay_ms=delay_ms, noise_mm=noise_mm,
            noise_deg=noise_deg, blur=blur, seed=seed, pixel_noise=pixel_noise,
            noise_mode=noise_mode, shm=shm, watchdog_ms=watchdog_ms,
            physics_hz=physics_hz, slip=slip, key_hex=key_hex, faults=faults, instance=instance,
        )
        if ball == "":
            settings = settings.model_copy(update={"ball": ""})
        try:
            service.parse_poses(settings.start, settings.robots)
            if settings.physics_hz < 200:
                raise ValueError("physics must step at >= 200 Hz")
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        service.main(settings, duration_s=duration)

    @bench.command("camera")
    def bench_camera(
        robots: int = typer.Option(22, "--robots"),
        width: int = typer.Option(1280, "--width"),
        height: int = typer.Option(1024, "--height"),
        frames: int = typer.Option(300, "--frames"),
        publish: bool = typer.Option(True, "--publish/--no-publish", help="also put on zenoh"),
        live: bool = typer.Option(
            False, "--live/--no-live", help="measure a real simbot process instead"
        ),
        fps: float = typer.Option(60.0, "--fps", help="camera rate for --live"),
        seconds: float = typer.Option(10.0, "--seconds", help="measured seconds for --live"),
        delay_ms: float = typer.Option(150.0, "--delay-ms", help="sensor delay for --live"),
        noise_mode: str = typer.Option("static", "--noise-mode", help="for --live"),
        shm: bool = typer.Option(True, "--shm/--no-shm", help="for --live"),
        json_path: Path | None = typer.Option(None, "--json"),
    ) -> None:
        """Virtual-camera render (and publish) rate at a resolution with N robots."""
        from soccer.tools.bench import simbot as b

        if live:
            b.live(robots=robots, width=width, height=height, fps=fps, seconds=seconds,
                   delay_ms=delay_ms, noise_mode=noise_mode, shm=shm,
                   json_path=json_path)
        else:
            b.run(robots=robots, width=width, height=height, frames=frames, publish=publish,
                  json_path=json_path)
