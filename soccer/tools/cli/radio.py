"""CLI: `soccer-host radio ...` and `soccer-host bench radio ...`."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer, bench: typer.Typer) -> None:
    @app.command("radio")
    def radio(
        link: str | None = typer.Option(
            None, "--link", help="udp://127.0.0.1:PORT or serial:///dev/ttyUSB0?baud=N"
        ),
        connect: list[str] = typer.Option([], "--connect", help="zenoh endpoint (repeatable)"),
        config: Path | None = typer.Option(None, "--config", help="TOML file ([radio] table)"),
        robots: str | None = typer.Option(None, "--robots", help="ids: '0-10', '0,3,5-7'"),
        tick_ms: float | None = typer.Option(None, "--tick-ms", help="radio tick period, ms"),
        send: str | None = typer.Option(
            None, "--send", help="cmd (default): as soon as a tick's commands are in; tick"
        ),
        coalesce_ms: float | None = typer.Option(
            None, "--coalesce-ms", help="send at most this long after the first new command"
        ),
        stale_ms: float | None = typer.Option(
            None, "--stale-ms", help="cmd older than this -> send STOP"
        ),
        key_hex: str | None = typer.Option(None, "--key-hex", help="HMAC key (hex) to sign with"),
        faults: str | None = typer.Option(
            None, "--faults", help="inject faults, e.g. 'loss=0.3,corrupt=0.1,duplicate=0.1'"
        ),
        fault_seed: int | None = typer.Option(None, "--fault-seed"),
        instance: str | None = typer.Option(None, "--instance", help="instance name"),
        duration: float | None = typer.Option(None, "--duration", help="stop after N seconds"),
    ) -> None:
        """Radio adapter: robots' cmd in, radio packets out, feedback and stats back."""
        from soccer.fabric.bus import parse_ids
        from soccer.fabric.config import ConfigError, load_settings
        from soccer.radio import service

        settings = load_settings(
            service.RadioSettings, config, section="radio", link=link, connect=connect,
            robots=robots, tick_ms=tick_ms, send=send, coalesce_ms=coalesce_ms,
            stale_ms=stale_ms, key_hex=key_hex, faults=faults,
            fault_seed=fault_seed, instance=instance,
        )
        try:
            parse_ids(settings.robots)
            if settings.faults:
                service.FaultConfig.parse(settings.faults)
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
