"""`soccer-host web` and `soccer-host bench web`."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer, bench: typer.Typer) -> None:
    @app.command()
    def web(
        host: str | None = typer.Option(None, "--host", help="bind address [127.0.0.1]"),
        port: int | None = typer.Option(None, "--port", help="HTTP port [8000]"),
        connect: list[str] = typer.Option([], "--connect", help="Zenoh endpoint (repeatable)"),
        db: Path | None = typer.Option(None, "--db", help="SQLite goal store [data/goals.sqlite3]"),
        robots: int | None = typer.Option(None, "--robots", help="ids 0..N-1 are known [22]"),
        instance: str | None = typer.Option(None, "--instance", help="liveliness instance [0]"),
        cors_origin: list[str] = typer.Option([], "--cors-origin", help="allow this origin"),
        config: Path | None = typer.Option(None, "--config", help="TOML file ([web] table)"),
        duration: float | None = typer.Option(None, help="stop after this many seconds"),
    ) -> None:
        """Serve the REST API, WebSocket telemetry and the dashboard (SOCCER_API_TOKEN: auth)."""
        from soccer.fabric.config import load_settings
        from soccer.web.service import WebSettings, main

        settings = load_settings(
            WebSettings, config, "web", host=host, port=port, connect=connect, db=db,
            robots=robots, instance=instance, cors_origins=cors_origin,
        )  # fmt: skip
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
