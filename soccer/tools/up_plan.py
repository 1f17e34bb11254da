"""The process set of `soccer-host up`, as data (pure: no processes started here).

`Child` is one service process (soccer-host arguments, environment, dependencies, the
liveliness key that says it is ready); `plan()` builds the whole set from `UpOptions` with
the same command lines and `SOCCER_*` variables docker-compose.yml uses, derived from the
services' settings classes. `busy_ports`
checks the ports first; `describe` prints a child as a shell line (`up --dry-run`).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from soccer.fabric.bus import DEFAULT_ENDPOINT, keys
from soccer.fabric.config import ServiceSettings, settings_env

ROUTER_ALIVE = keys.alive("router", "0")


@dataclass(frozen=True)
class Child:
    """One service process of the system."""

    name: str
    args: tuple[str, ...]  # soccer-host arguments: `python -m soccer.tools.cli *args`
    alive: str  # liveliness key expression it declares once ready
    depends_on: tuple[str, ...] = ()
    env: Mapping[str, str] = field(default_factory=dict)
    command: tuple[str, ...] | None = None  # a full argv instead of soccer-host (tests)

    def argv(self, python: str = sys.executable) -> list[str]:
        if self.command is not None:
            return list(self.command)
        return [python, "-m", "soccer.tools.cli", *self.args]


@dataclass(frozen=True)
class UpOptions:
    """What `soccer-host up` can vary. Defaults: a newcomer's three-robot demo."""

    robots: int = 3
    delay_ms: float = 150.0  # simulated sensor delay (the paper's 150 ms / 800 ms)
    port: int = 8000  # web dashboard port
    host: str = "127.0.0.1"  # web bind address
    listen: str = DEFAULT_ENDPOINT  # the router's endpoint
    radio_port: int = 47300  # UDP port simbot listens on for radio packets
    # the radio sends each control tick's commands as soon as they are in (`send=cmd`);
    # its tick is only the keep-alive when no commands come (the robots' watchdog is 100 ms)
    radio_tick_ms: float = 1000.0 / 60.0
    camera: bool = True  # virtual camera + vision; off: no poses, control goes stale
    data_dir: str = ".soccer"  # web's goal database lives here
    log_level: str = "INFO"
    extra: Mapping[str, Sequence[str]] = field(default_factory=dict)  # per-child extra args
    # per-child setting values, e.g. {"control": {"goal_tol_m": 0.01}}: validated by the
    # child's settings class and passed as its SOCCER_* variables
    settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    env: Mapping[str, Mapping[str, str]] = field(default_factory=dict)  # per-child raw env
    record: str | None = None  # also record every topic to this MCAP file
    pattern: str = "project"  # marker pattern simbot draws and vision decodes (docs/vision.md)


def connect_endpoint(listen: str) -> str:
    """The endpoint a local client dials for a router listening on `listen`."""
    proto, _, addr = listen.partition("/")
    host, _, port = addr.rpartition(":")
    if host in ("0.0.0.0", "[::]", ""):
        host = "127.0.0.1"
    return f"{proto}/{host}:{port}"


def plan(opts: UpOptions) -> list[Child]:
    """The process set of `up`, in a valid start order.

    Services are configured through their `SOCCER_*` environment variables, derived from
    each service's settings class after validating the values there (`settings_env`), so
    the command lines are exactly the ones docker-compose.yml runs and a bad value fails
    before anything starts; only the router differs (compose uses the official image).
    """
    from soccer.control.settings import ControlSettings
    from soccer.radio.service import RadioSettings
    from soccer.simbot.service import SimbotSettings
    from soccer.vision.service import VisionSettings
    from soccer.web.service import WebSettings

    if not 1 <= opts.robots <= 32:
        raise ValueError(f"--robots must be 1..32, got {opts.robots}")
    common: dict[str, Any] = {
        "connect": [connect_endpoint(opts.listen)], "log_level": opts.log_level,
    }
    radio = f"udp://127.0.0.1:{opts.radio_port}"
    x = opts.extra

    def env(cls: type[ServiceSettings], values: Mapping[str, Any]) -> dict[str, str]:
        given = {**common, **values}
        return settings_env(cls.model_validate(given), given)

    def child(
        name: str, cls: type[ServiceSettings], values: dict[str, Any], deps: tuple[str, ...]
    ) -> Child:
        return Child(
            name, (name, *x.get(name, ())), keys.alive(name, "0"), deps,
            {**env(cls, {**values, **opts.settings.get(name, {})}), **opts.env.get(name, {})},
        )

    children = [
        Child("router", ("router", "--listen", opts.listen, *x.get("router", ())), ROUTER_ALIVE),
        child(
            "simbot", SimbotSettings,
            {"robots": opts.robots, "radio": radio, "delay_ms": opts.delay_ms,
             "camera": opts.camera, "pattern": opts.pattern},
            ("router",),
        ),
        child(
            "radio", RadioSettings, {"link": radio, "tick_ms": opts.radio_tick_ms},
            ("router", "simbot"),
        ),
    ]
    if opts.camera:
        children.append(child(
            "vision", VisionSettings, {"camera": 0, "source": "zenoh", "pattern": opts.pattern},
            ("router", "simbot"),
        ))
    ids = f"0-{opts.robots - 1}" if opts.robots > 1 else "0"
    children += [
        child(
            "control", ControlSettings,
            {"robots": ids, "delay_ms": opts.delay_ms, "instance": "0"},
            ("router", "radio", *(("vision",) if opts.camera else ())),
        ),
        child(
            "web", WebSettings,
            {"host": opts.host, "port": opts.port, "robots": opts.robots,
             "db": Path(opts.data_dir) / "goals.sqlite3"},
            ("router",),
        ),
    ]
    if opts.record:
        children.append(Child(
            "record", ("record", opts.record), "soccer/alive/record/0", ("router",),
            env(ServiceSettings, {}),
        ))
    return children


def busy_ports(opts: UpOptions) -> list[str]:
    """Ports `up` needs that something else already holds (a clear message beats a
    child dying with 'address in use')."""
    import socket

    problems = []
    proto, _, addr = opts.listen.partition("/")
    host, _, port = addr.rpartition(":")
    wanted = [
        ("router", socket.SOCK_STREAM, host.strip("[]") or "127.0.0.1", port, "--listen"),
        ("web", socket.SOCK_STREAM, opts.host, str(opts.port), "--port"),
        ("simbot radio", socket.SOCK_DGRAM, "127.0.0.1", str(opts.radio_port), "--radio-port"),
    ]
    for what, kind, h, p, option in wanted:
        if (what == "router" and proto != "tcp") or not p.isdigit():
            continue
        with socket.socket(socket.AF_INET6 if ":" in h else socket.AF_INET, kind) as s:
            if kind == socket.SOCK_STREAM:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((h, int(p)))
            except OSError as exc:
                problems.append(
                    f"{what} port {h}:{p} is not free ({exc.strerror}); is another "
                    f"soccer-host up running? Choose another with {option}"
                )
    return problems


def describe(c: Child) -> str:
    """`SOCCER_X=... soccer-host ARGS`, the way a shell would run the child."""
    import shlex

    env = " ".join(f"{k}={shlex.quote(v)}" for k, v in sorted(c.env.items()))
    return f"{env + ' ' if env else ''}soccer-host {shlex.join(c.args)}"
