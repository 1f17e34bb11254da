"""CLI: `soccer-host control ...` and `soccer-host bench loop ...`."""

from __future__ import annotations

from pathlib import Path

import typer

from soccer.tools.cli.options import duration_option, service_command


def register(app: typer.Typer, bench: typer.Typer) -> None:
    from soccer.control.settings import ControlSettings

    @service_command(app.command("control"), ControlSettings, "control",
                     extra=[duration_option("stop after N seconds")])
    def control(settings: ControlSettings, duration: float | None) -> None:
        """Run the per-robot control loops (poses/goals/e-stop in, cmd/telemetry out)."""
        from soccer.control import service

        try:
            service.main(settings, duration_s=duration)
        except service.ClaimError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(3) from None

    bench.command("loop")(bench_loop)
    bench.command("codec")(bench_codec)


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


def bench_codec(
    robots: int = typer.Option(22, "--robots", help="robots per frame / batch"),
    repeats: int = typer.Option(2000, "--repeats", help="timed calls per figure"),
    json_path: Path | None = typer.Option(None, "--json", help="also write results here"),
) -> None:
    """Hot-path codecs: pydantic vs the msgspec structs generated from the models."""
    import json

    from soccer.tools.bench.codec import print_table, run

    r = run(robots, repeats)
    print_table(r)
    if json_path is not None:
        json_path.write_text(json.dumps(r, indent=2))
