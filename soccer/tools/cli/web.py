"""`soccer-host web` and `soccer-host bench web`."""

from __future__ import annotations

from pathlib import Path

import typer

from soccer.tools.cli.options import duration_option, service_command


def register(app: typer.Typer, bench: typer.Typer) -> None:
    from soccer.web.service import WebSettings

    @service_command(app.command("web"), WebSettings, "web",
                     flags={"cors_origins": "--cors-origin"}, extra=[duration_option()])
    def web(settings: WebSettings, duration: float | None) -> None:
        """Serve the REST API, WebSocket telemetry and the dashboard (SOCCER_API_TOKEN: auth)."""
        from soccer.web.service import main

        main(settings, duration_s=duration)

    @bench.command("web")
    def bench_web(
        json_path: Path | None = typer.Option(None, "--json", help="write results here"),
        clients: int = typer.Option(10, help="WebSocket clients"),
        robots: int = typer.Option(22, help="robots publishing telemetry"),
        rate: float = typer.Option(60.0, help="telemetry rate per robot, Hz"),
        seconds: float = typer.Option(10.0, help="measurement window, s"),
        puts: int = typer.Option(200, help="goal PUTs to time"),
    ) -> None:
        """WebSocket fan-out CPU share and lag; goal PUT latency (web as a subprocess)."""
        from soccer.tools.bench.web import run

        run(json_path=json_path, clients=clients, robots=robots, rate_hz=rate,
            seconds=seconds, puts=puts)  # fmt: skip
