"""CLI: `soccer-host control ...` and `soccer-host bench loop ...`."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer, bench: typer.Typer) -> None:
    @app.command("control")
    def control(
        robots: str | None = typer.Option(None, "--robots", help="ids: '0-10', '0,3,5-7'"),
        connect: list[str] = typer.Option([], "--connect", help="zenoh endpoint (repeatable)"),
        config: Path | None = typer.Option(
            None, "--config", help="TOML file (a \\[control] table)"
        ),
        period_ms: float | None = typer.Option(None, "--period-ms", help="control period"),
        stale_ms: float | None = typer.Option(
            None, "--stale-ms", help="pose stale after expected delay + this"
        ),
        delay_ms: float | None = typer.Option(None, "--delay-ms", help="expected sensor delay"),
        controller: str | None = typer.Option(
            None, "--controller", help="default controller (pid, fuzzy, pfc, pfc-delay, kanayama)"
        ),
        instance: str | None = typer.Option(None, "--instance", help="instance name"),
        actuation_delay_ms: float | None = typer.Option(
            None, "--actuation-delay-ms", help="cmd issue -> wheels, modelled by the predictor"
        ),
        align: bool | None = typer.Option(
            None, "--align/--no-align", help="phase-align ticks to pose arrivals"
        ),
        telemetry: bool | None = typer.Option(None, "--telemetry/--no-telemetry"),
        trigger: str | None = typer.Option(
            None, "--trigger", help="frame (default): tick when a frame's poses are in; or grid"
        ),
        cmd_express: bool | None = typer.Option(
            None, "--cmd-express/--no-cmd-express", help="send each cmd at once (no batching)"
        ),
        duration: float | None = typer.Option(None, "--duration", help="stop after N seconds"),
        avoid: str | None = typer.Option(
            None, "--avoid", help="avoidance: orca (default), sample, none, off"
        ),
    ) -> None:
        """Run the per-robot control loops (poses/goals/e-stop in, cmd/telemetry out)."""
        from soccer.control import service
        from soccer.fabric.bus import parse_ids
        from soccer.fabric.config import ConfigError, load_settings

        settings = load_settings(
            service.ControlSettings,
            config,
            section="control",
            robots=robots,
            connect=connect,
            period_ms=period_ms,
            stale_ms=stale_ms,
            delay_ms=delay_ms,
            controller=controller,
            instance=instance,
            actuation_delay_ms=actuation_delay_ms,
            align=align,
            telemetry=telemetry,
            trigger=trigger,
            cmd_express=cmd_express,
            avoid=avoid,
        )
        try:
            parse_ids(settings.robots)
            settings.loop_params()
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        try:
            service.main(settings, duration_s=duration)
        except service.ClaimError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(3) from None

    @bench.command("loop")
    def bench_loop(
        robots: int = typer.Option(22, "--robots", help="robots for the latency run"),
        rate: float = typer.Option(60.0, "--rate", help="pose rate and control rate, Hz"),
        seconds: float = typer.Option(5.0, "--seconds", help="measured seconds per run"),
        sweep: str = typer.Option(
            "22,32", "--sweep", help="robot counts for the capacity sweep ('' to skip)"
        ),
        align: bool = typer.Option(True, "--align/--no-align"),
        cmd_express: bool = typer.Option(False, "--cmd-express/--no-cmd-express"),
        trigger: str = typer.Option("frame", "--trigger", help="control's --trigger"),
        nice: int = typer.Option(
            0, "--nice", help="niceness increment for router/control/bench (e.g. -10)"
        ),
        rt: int = typer.Option(
            0, "--rt", help="SCHED_FIFO priority for router/control/bench (0: normal)"
        ),
        pin: bool = typer.Option(
            False, "--pin/--no-pin",
            help="control on the last CPU, router and bench on the others (sched_setaffinity)",
        ),
        floor: bool = typer.Option(
            True, "--floor/--no-floor", help="first measure the transport floor (echo process)"
        ),
        json_path: Path | None = typer.Option(None, "--json", help="also write results here"),
    ) -> None:
        """Pose published -> cmd received latency across processes over a real router."""
        from soccer.tools.bench.loop import run_bench

        run_bench(
            robots=robots,
            rate_hz=rate,
            seconds=seconds,
            sweep=[int(s) for s in sweep.split(",") if s.strip()],
            align=align,
            cmd_express=cmd_express,
            trigger=trigger,
            nice=nice,
            rt=rt,
            pin=pin,
            floor=floor,
            json_path=json_path,
        )
