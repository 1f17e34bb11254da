"""CLI: `soccer-host radio ...` and `soccer-host bench radio ...`."""

from __future__ import annotations

from pathlib import Path

import typer

from soccer.tools.cli.options import duration_option, service_command


def register(app: typer.Typer, bench: typer.Typer) -> None:
    from soccer.radio.service import RadioSettings

    @service_command(app.command("radio"), RadioSettings, "radio",
                     extra=[duration_option("stop after N seconds")])
    def radio(settings: RadioSettings, duration: float | None) -> None:
        """Radio adapter: robots' cmd in, radio packets out, feedback and stats back."""
        from soccer.fabric.config import ConfigError
        from soccer.radio import service

        try:  # the link must open (a free port, a device that is there)
            service.make_transport(settings.link, "host", "", 0).close()
        except (ValueError, OSError) as exc:
            raise ConfigError(str(exc)) from None
        service.main(settings, duration_s=duration)

    @bench.command("radio")
    def bench_radio(
        robots: int = typer.Option(22, "--robots"),
        rate: float = typer.Option(60.0, "--rate", help="cmd rate per robot and radio tick, Hz"),
        seconds: float = typer.Option(5.0, "--seconds", help="latency run length"),
        fuzz: int = typer.Option(1_000_000, "--fuzz", help="random/mutated packets to decode"),
        tick_ms: float | None = typer.Option(
            None, "--tick-ms", help="radio tick for the latency run (default 1000/rate)"
        ),
        json_path: Path | None = typer.Option(None, "--json", help="also write results here"),
    ) -> None:
        """Codec speed, a fuzz run, and cmd-published -> datagram-received latency."""
        from soccer.tools.bench.radio import run

        run(robots=robots, rate_hz=rate, seconds=seconds, fuzz=fuzz, json_path=json_path,
            tick_ms=tick_ms)
