"""CLI: `soccer-host up`, `record`, `replay`, `health`, `bench live`."""

from __future__ import annotations

import json
import os
import shlex
import signal
import sys
import threading
from pathlib import Path

import typer

from soccer.fabric.bus import DEFAULT_ENDPOINT
from soccer.fabric.runner import SIGNALS, stop_on_signals


def _stop_on_signals() -> threading.Event:
    return stop_on_signals((*SIGNALS, signal.SIGHUP))


def env_connect() -> list[str]:
    """`SOCCER_CONNECT` as the services read it (a JSON list, or comma separated)."""
    raw = os.environ.get("SOCCER_CONNECT", "").strip()
    if not raw:
        return [DEFAULT_ENDPOINT]
    if raw.startswith("["):
        return [str(e) for e in json.loads(raw)]
    return [e for e in raw.replace(" ", ",").split(",") if e]


def _parse_child_args(items: list[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for item in items:
        name, sep, rest = item.partition("=")
        if not sep or not name:
            raise typer.BadParameter(f"expected NAME=ARGS, got {item!r}", param_hint="--args")
        out.setdefault(name.strip(), []).extend(shlex.split(rest))
    return out


def register(app: typer.Typer, bench: typer.Typer) -> None:
    app.command()(up)
    app.command()(health)
    app.command("record")(record_cmd)
    app.command()(replay)
    bench.command("live")(bench_live)


def up(
    robots: int = typer.Option(3, "--robots", min=1, max=32, help="simulated robots"),
    delay_ms: float = typer.Option(
        150.0, "--delay-ms", min=0, max=5000, help="simulated camera delay, ms"
    ),
    port: int = typer.Option(8000, "--port", min=1, max=65535, help="web dashboard port"),
    host: str = typer.Option("127.0.0.1", "--host", help="web bind address"),
    listen: str = typer.Option(DEFAULT_ENDPOINT, "--listen", help="the router's endpoint"),
    radio_port: int = typer.Option(
        47300, "--radio-port", min=1, max=65535, help="UDP port of the simbot radio link"
    ),
    camera: bool = typer.Option(
        True, "--camera/--no-camera", help="virtual camera + vision (off: no poses)"
    ),
    data_dir: Path = typer.Option(Path(".soccer"), "--data-dir", help="goal database dir"),
    record: Path | None = typer.Option(
        None, "--record", help="also record every topic to this .mcap file"
    ),
    log_dir: Path | None = typer.Option(None, "--log-dir", help="also write NAME.log here"),
    child_args: list[str] = typer.Option(
        [], "--args", help="extra arguments for one child: NAME='ARGS' (repeatable)"
    ),
    duration: float | None = typer.Option(
        None, "--duration", min=0, help="stop after this many seconds (tests)"
    ),
    start_timeout: float = typer.Option(90.0, "--start-timeout", min=1),
    dry_run: bool = typer.Option(False, "--dry-run", help="print the command lines only"),
    pattern: str = typer.Option(
        "project", "--pattern",
        help="marker pattern simbot draws and vision decodes: project | ssl2010 | JSON file",
    ),
) -> None:
    """Run the whole system on this machine: router, simbot, radio, vision, control, web."""
    from soccer.tools import up as up_mod
    from soccer.tools import up_plan

    opts = up_plan.UpOptions(
        robots=robots, delay_ms=delay_ms, port=port, host=host, listen=listen,
        radio_port=radio_port, camera=camera, data_dir=str(data_dir),
        extra=_parse_child_args(child_args), record=str(record) if record else None,
        pattern=pattern,
    )
    try:
        children = up_plan.plan(opts)
    except ValueError as exc:  # a bad value for a child's setting, e.g. --pattern
        typer.echo(f"[up] cannot start: {exc}", err=True)
        raise typer.Exit(2) from None
    if dry_run:
        for c in children:
            deps = f"  (after {', '.join(c.depends_on)})" if c.depends_on else ""
            typer.echo(f"{c.name}: {up_plan.describe(c)}{deps}")
        return
    problems = up_plan.busy_ports(opts)
    if problems:
        for p in problems:
            typer.echo(f"[up] cannot start: {p}", err=True)
        raise typer.Exit(1)
    stop = _stop_on_signals()
    runner = up_mod.Up(
        children, connect=up_plan.connect_endpoint(listen), log_dir=log_dir,
        start_timeout_s=start_timeout,
    )
    url = f"http://{'127.0.0.1' if host in ('0.0.0.0', '::') else host}:{port}/"
    banner = [
        f"dashboard: {url}",
        f"REST API docs: {url}docs   zenoh router: {listen}",
        f"set a goal: curl -X PUT {url}api/robots/0/goal -H 'content-type: application/json'"
        " -d '{\"x\": 1.0, \"y\": 1.0, \"theta\": 1.57}'",
        "Ctrl-C stops everything",
    ]
    code = up_mod.run(runner, stop=stop, duration_s=duration, banner=banner)
    # every child is stopped; do not wait for Zenoh's background tasks at exit
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def health(
    service: str = typer.Option(..., "--service", help="service name, e.g. vision"),
    instance: str = typer.Option("*", "--instance", help="instance (default: any)"),
    connect: list[str] = typer.Option(
        [], "--connect", help="router endpoint (default: $SOCCER_CONNECT or local)"
    ),
    timeout: float = typer.Option(3.0, "--timeout", min=0.1, max=60),
) -> None:
    """Exit 0 if the service's liveliness token is up (for container healthchecks)."""
    from soccer.fabric import bus

    key = bus.keys.alive(service, instance)
    with bus.open_session(connect or env_connect()) as session:
        ok = bus.wait_alive(session, key, timeout_s=timeout)
    typer.echo(f"{key}: {'alive' if ok else 'NOT alive'}")
    raise typer.Exit(0 if ok else 1)


def record_cmd(
    file: Path = typer.Argument(..., help="output .mcap file"),
    connect: list[str] = typer.Option([], "--connect", help="router endpoint (repeatable)"),
    frames: bool = typer.Option(False, "--frames/--no-frames", help="also raw frames"),
    duration: float | None = typer.Option(None, "--duration", min=0),
) -> None:
    """Record every soccer/** topic to MCAP (opens in Foxglove); Ctrl-C to stop."""
    from soccer.fabric import bus
    from soccer.tools import record

    stop = _stop_on_signals()
    ready = threading.Event()

    def announce() -> None:
        if ready.wait(10):
            typer.echo(f"recording to {file}", err=True)

    with bus.open_session(connect or env_connect()) as session:
        threading.Thread(target=announce, daemon=True).start()
        result = record.record(
            session, file, frames=frames, stop=stop, ready=ready, duration_s=duration
        )
    for topic, n in sorted(result.counts.items()):
        typer.echo(f"{n:8d}  {topic}")
    typer.echo(f"{result.total:8d}  messages in {file}")


def replay(
    file: Path = typer.Argument(..., exists=True, dir_okay=False, help="an .mcap file"),
    connect: list[str] = typer.Option([], "--connect", help="router endpoint (repeatable)"),
    speed: float = typer.Option(1.0, "--speed", min=0.01, max=100.0),
    duration: float | None = typer.Option(None, "--duration", min=0),
) -> None:
    """Publish a recording back onto Zenoh with its original timing."""
    from soccer.fabric import bus
    from soccer.tools import replay

    stop = _stop_on_signals()
    with bus.open_session(connect or env_connect()) as session:
        sent = replay.replay(session, file, speed=speed, stop=stop, duration_s=duration)
    typer.echo(f"replayed {sum(sent.values())} messages on {len(sent)} topics")


def bench_live(
    delays_ms: str = typer.Option("150,800", "--delays-ms", help="comma-separated"),
    controller: str = typer.Option("pfc-delay", "--controller"),
    timeout: float = typer.Option(40.0, "--timeout", min=5, max=600, help="s per run"),
    width: int | None = typer.Option(None, "--width", help="camera width (default simbot's)"),
    height: int | None = typer.Option(None, "--height"),
    json_path: Path | None = typer.Option(None, "--json"),
    offline: bool = typer.Option(True, "--offline/--no-offline", help="also run offline"),
    verbose: bool = typer.Option(False, "--verbose", help="show the services' logs"),
    radio_tick_ms: float | None = typer.Option(
        None, "--radio-tick-ms", min=1, max=100,
        help="radio keep-alive tick (default up's: 16.667 ms)",
    ),
    repeats: int = typer.Option(
        3, "--repeats", min=1, max=20,
        help="live runs per delay (their mean is compared: one run's RMS varies ~15%)",
    ),
    control_args: str = typer.Option("", "--control-args", help="extra control options"),
) -> None:
    """The paper's scenario live through every process; tracking error vs offline."""
    from soccer.tools.bench import live as live_bench

    cam: list[str] = []
    if width:
        cam += ["--width", str(width)]
    if height:
        cam += ["--height", str(height)]
    rows = live_bench.main(
        delays_ms=[float(d) for d in delays_ms.split(",") if d.strip()],
        controller=controller, timeout_s=timeout, offline_too=offline,
        simbot_args=tuple(cam), verbose=verbose, radio_tick_ms=radio_tick_ms,
        repeats=repeats, control_args=tuple(shlex.split(control_args)),
    )
    typer.echo(live_bench.table(rows))
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps({"results": rows}, indent=2))
    if any(r.get("error") for r in rows):
        sys.exit(1)
