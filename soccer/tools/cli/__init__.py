"""`soccer-host`: one CLI for every service, tool and benchmark.

Each package contributes its commands through a `register(app, bench)` function in
its own `cli` module; heavy imports (cv2, zenoh, fastapi) happen inside the commands.
"""

from __future__ import annotations

import logging
from pathlib import Path

import typer

app = typer.Typer(no_args_is_help=True, help="Soccer-robot host: vision, control, radio, web.")
bench = typer.Typer(no_args_is_help=True, help="Benchmarks that print numbers.")
app.add_typer(bench, name="bench")


@app.callback()
def _root(
    log_level: str = typer.Option("INFO", "--log-level", envvar="SOCCER_LOG_LEVEL"),
) -> None:
    logging.basicConfig(
        level=log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )


@app.command()
def router(
    listen: list[str] = typer.Option(
        ["tcp/127.0.0.1:7447"], "--listen", help="endpoint to listen on (repeatable)"
    ),
    connect: list[str] = typer.Option(
        [], "--connect", envvar="SOCCER_ROUTER_CONNECT",
        help="another router to mesh with, e.g. tcp/OTHER:7447 (repeatable; the variable "
        "takes a space-separated list)",
    ),
    instance: str = typer.Option(
        "0", "--instance", help="name in soccer/alive/router/<instance> (one per router)"
    ),
    duration: float | None = typer.Option(None, help="stop after this many seconds"),
    health_file: str | None = typer.Option(
        None, "--health-file", envvar="SOCCER_HEALTH_FILE",
        help="heartbeat file for container healthchecks",
    ),
) -> None:
    """Run a Zenoh router in-process; several routers mesh with --connect."""
    from soccer.fabric import router as router_mod

    router_mod.main(
        listen=listen, connect=connect, duration_s=duration, health_file=health_file,
        instance=instance,
    )


@app.command()
def schemas(out: Path | None = typer.Option(None, "--out", help="write to this file")) -> None:
    """Print (or write) the JSON Schema of every message."""
    from soccer.kernel.messages import dumps_schemas

    text = dumps_schemas()
    if out:
        out.write_text(text)
    else:
        typer.echo(text)


def _register_all() -> None:
    from soccer.tools.cli import control, experiment, radio, simbot, up, vision, web

    for module in (experiment, control, radio, simbot, vision, web, up):
        module.register(app, bench)


_register_all()

if __name__ == "__main__":
    app()
