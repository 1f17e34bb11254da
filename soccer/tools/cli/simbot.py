"""CLI: `soccer-host simbot ...` (and `soccer-host bench camera`)."""

from __future__ import annotations

from pathlib import Path

import typer

from soccer.tools.cli.options import duration_option, service_command


def register(app: typer.Typer, bench: typer.Typer) -> None:
    from soccer.simbot.service import SimbotSettings

    @service_command(app.command("simbot"), SimbotSettings, "simbot",
                     extra=[duration_option("stop after N seconds")])
    def simbot(settings: SimbotSettings, duration: float | None) -> None:
        """Simulated robots (physics, firmware on the radio link) and the virtual camera."""
        from soccer.simbot import service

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
