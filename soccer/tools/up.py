"""`soccer-host up`: the whole system on one machine, one process per service.

The process set is data (`soccer.tools.up_plan`: `Child`, `plan()`); `docker-compose.yml` runs the
same command lines, one container each.

`Up` starts the children in readiness order: a child starts once every child it
depends on has declared its liveliness token (`soccer/alive/{service}/{instance}`),
never after a fixed sleep. Each child runs in its own process group, its output is
forwarded line by line with a `[name]` prefix, and on stop (Ctrl-C, SIGTERM, a child
dying, the end of `duration_s`) the children get SIGTERM in reverse start order and
SIGKILL after a timeout, process group and all, so nothing is left behind.
"""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from soccer.fabric.bus import DEFAULT_ENDPOINT, keys
from soccer.tools.launch import Launched
from soccer.tools.up_plan import Child, describe

# The guardian: a tiny process that outlives `up` only to clean up after it. `up` tells
# it each child's process group ("+PGID" / "-PGID" lines on its stdin); when its stdin
# closes without "-" for a group (`up` was SIGKILLed or crashed), it terminates and then
# kills those groups. No prctl, no cooperation from the children needed.
GUARDIAN = """
import os, signal, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
groups = set()
for line in sys.stdin:
    line = line.strip()
    if line[:1] == "+":
        groups.add(int(line[1:]))
    elif line[:1] == "-":
        groups.discard(int(line[1:]))
def alive(g):
    try:
        os.killpg(g, 0)
        return True
    except OSError:
        return False
for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 0.0)):
    for g in list(groups):
        try:
            os.killpg(g, sig)
        except OSError:
            groups.discard(g)
    end = time.monotonic() + wait
    while groups and time.monotonic() < end:
        groups = {g for g in groups if alive(g)}
        time.sleep(0.1)
"""


class StartError(RuntimeError):
    """A child failed to come up; `.child` names it."""

    def __init__(self, child: str, reason: str) -> None:
        super().__init__(f"{child}: {reason}")
        self.child = child
        self.reason = reason


@dataclass
class Running:
    child: Child
    launched: Launched

    @property
    def proc(self) -> subprocess.Popen[bytes]:
        return self.launched.proc


class Up:
    """Starts, watches and stops a process set."""

    def __init__(
        self,
        children: Sequence[Child],
        *,
        connect: str = DEFAULT_ENDPOINT,
        out: IO[str] | None = None,
        log_dir: Path | None = None,
        start_timeout_s: float = 90.0,
        stop_timeout_s: float = 8.0,
        env: Mapping[str, str] | None = None,
    ) -> None:
        names = [c.name for c in children]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate child names: {names}")
        for c in children:
            missing = [d for d in c.depends_on if d not in names]
            if missing:
                raise ValueError(f"{c.name} depends on unknown {missing}")
        self.children = list(children)
        self.connect = connect
        self.out = out or sys.stdout
        self.log_dir = log_dir
        self.start_timeout_s = start_timeout_s
        self.stop_timeout_s = stop_timeout_s
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.running: dict[str, Running] = {}
        self.order: list[str] = []  # start order, for reverse-order shutdown
        self._alive: set[str] = set()
        self._alive_lock = threading.Lock()
        self._out_lock = threading.Lock()
        self._width = max(len(n) for n in names) if names else 0
        self._session: Any = None
        self._live_sub: Any = None
        self._guardian: subprocess.Popen[str] | None = None

    def _guard(self, line: str) -> None:
        """Tell the guardian about a process group (starting it on first use)."""
        if self._guardian is None or self._guardian.poll() is not None:
            self._guardian = subprocess.Popen(
                [sys.executable, "-c", GUARDIAN], stdin=subprocess.PIPE, text=True,
                start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )
        try:
            assert self._guardian.stdin is not None
            self._guardian.stdin.write(line + "\n")
            self._guardian.stdin.flush()
        except (BrokenPipeError, OSError):
            pass

    # ---- output -------------------------------------------------------------------
    def say(self, text: str, name: str = "up") -> None:
        with self._out_lock:
            self.out.write(f"[{name}]{' ' * max(0, self._width - len(name))} {text}\n")
            self.out.flush()

    # ---- liveliness ----------------------------------------------------------------
    def _on_token(self, sample: Any) -> None:
        import zenoh

        key = str(sample.key_expr)
        with self._alive_lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(key)
            else:
                self._alive.discard(key)

    def is_ready(self, name: str, query: bool = False) -> bool:
        """Whether the child's token is live (from the subscriber; `query`: ask too)."""
        import zenoh

        key = zenoh.KeyExpr(self._child(name).alive)
        with self._alive_lock:
            if any(key.intersects(zenoh.KeyExpr(k)) for k in self._alive):
                return True
        if query and self._session is not None:
            from soccer.fabric import bus

            return bool(bus.alive_tokens(self._session, str(key), timeout_s=0.5))
        return False

    def _open_session(self) -> None:
        if self._session is None:
            from soccer.fabric import bus

            self._session = bus.open_session([self.connect])
            self._live_sub = self._session.liveliness().declare_subscriber(
                keys.ALL_ALIVE, self._on_token, history=True
            )

    # ---- children -----------------------------------------------------------------
    def _child(self, name: str) -> Child:
        for c in self.children:
            if c.name == name:
                return c
        raise KeyError(name)

    def spawn(self, name: str) -> Running:
        """Start one child now (no dependency check)."""
        c = self._child(name)
        if name in self.running and self.running[name].proc.poll() is None:
            raise RuntimeError(f"{name} is already running")
        if self.log_dir:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        launched = Launched(
            c.args, argv=c.argv(), env={**self.env, **c.env}, cwd=None,
            log_path=self.log_dir / f"{name}.log" if self.log_dir else None,
            on_line=functools.partial(self.say, name=name),
        )
        self._guard(f"+{launched.pid}")
        self.running[name] = Running(c, launched)
        if name in self.order:
            self.order.remove(name)
        self.order.append(name)
        self.say(f"started {name} (pid {launched.pid}): {describe(c)}")
        return self.running[name]

    def wait_ready(self, names: Sequence[str], timeout_s: float, stop: threading.Event) -> None:
        """Wait until every named child is ready; StartError if one dies or times out."""
        deadline = time.monotonic() + timeout_s
        pending = list(names)
        last_query = time.monotonic()
        while pending:
            if self._session is None and _reachable(self.connect):
                self._open_session()
            query = time.monotonic() - last_query > 0.5
            if query:
                last_query = time.monotonic()
            for n in list(pending):
                r = self.running.get(n)
                if r is None:
                    raise StartError(n, "was never started")
                code = r.proc.poll()
                if code is not None:
                    if r.launched.reader is not None:
                        r.launched.reader.join(2)
                    last = "\n    ".join(list(r.launched.tail)[-8:]) or "(no output)"
                    raise StartError(n, f"exited with code {code} during start-up:\n    {last}")
                if self.is_ready(n, query=query):
                    pending.remove(n)
                    self.say(f"{n} ready ({time.monotonic() - r.launched.t_start:.1f} s)")
            if not pending:
                return
            if time.monotonic() > deadline:
                raise StartError(pending[0], f"not ready after {timeout_s:.0f} s")
            if stop.wait(0.05):
                raise StartError(pending[0], "start-up interrupted")

    def start(self, stop: threading.Event | None = None) -> None:
        """Start every child in readiness order (dependencies ready first)."""
        stop = stop or threading.Event()
        deadline = time.monotonic() + self.start_timeout_s
        todo = [c.name for c in self.children if c.name not in self.running]
        ready = {n for n in self.running if self.running[n].proc.poll() is None}
        while todo:
            wave = [n for n in todo if all(d in ready for d in self._child(n).depends_on)]
            if not wave:
                raise StartError(todo[0], "its dependencies cannot start (dependency cycle?)")
            for n in wave:
                self.spawn(n)
                todo.remove(n)
            self.wait_ready(wave, max(1.0, deadline - time.monotonic()), stop)
            ready.update(wave)

    def restart(self, name: str, stop: threading.Event | None = None) -> None:
        """Stop a child (if running), wait for its token to go, start it, wait ready."""
        self.stop_child(name)
        deadline = time.monotonic() + 10.0
        while self._session is not None and time.monotonic() < deadline:
            if not self.is_ready(name, query=True):
                break
            time.sleep(0.1)
        self.spawn(name)
        self.wait_ready([name], self.start_timeout_s, stop or threading.Event())

    def stop_child(self, name: str, sig: int = signal.SIGTERM) -> int | None:
        """Signal one child's process group, wait, SIGKILL after the timeout."""
        r = self.running.get(name)
        if r is None:
            return None
        code = r.launched.stop(self.stop_timeout_s, sig)
        if r.launched.killed:
            self.say(f"{name} did not stop in {self.stop_timeout_s:.0f} s; killing it")
        self._guard(f"-{r.proc.pid}")
        return code

    def exited(self) -> list[tuple[str, int]]:
        return [
            (n, int(r.proc.returncode))
            for n, r in self.running.items()
            if r.proc.poll() is not None
        ]

    def shutdown(self) -> None:
        """Stop every child in reverse start order; closes the watcher session."""
        for name in reversed(self.order):
            r = self.running.get(name)
            if r is None:
                continue
            if name == "router" and self._session is not None:
                self._close_session()
            was_running = r.proc.poll() is None
            code = self.stop_child(name)
            if was_running:
                self.say(f"stopped {name} (exit code {code})")
        self._close_session()
        if self._guardian is not None:
            try:
                assert self._guardian.stdin is not None
                self._guardian.stdin.close()  # nothing left for it to do: it exits
                self._guardian.wait(10)
            except (OSError, subprocess.TimeoutExpired):
                self._guardian.kill()
            self._guardian = None

    def _close_session(self) -> None:
        """Close the watcher session, waiting at most 1 s: a session still dialling an
        endpoint that is not a working router can take seconds to close, so that
        finishes in the background (the `up` CLI exits with os._exit after shutdown)."""
        if self._session is not None:
            session, sub = self._session, self._live_sub
            self._session = None

            def close() -> None:
                try:
                    sub.undeclare()
                    session.close()
                except Exception:  # noqa: BLE001 - shutdown path
                    pass

            t = threading.Thread(target=close, daemon=True, name="up-session-close")
            t.start()
            t.join(1.0)

    def pids(self) -> dict[str, int]:
        return {n: r.proc.pid for n, r in self.running.items()}


def _reachable(endpoint: str) -> bool:
    """Whether a TCP endpoint accepts connections (other protocols: assume so).

    The watcher session is opened only once the router listens: a Zenoh session that
    is still dialling a router that never came up takes seconds to close.
    """
    import socket

    proto, _, addr = endpoint.partition("/")
    host, _, port = addr.rpartition(":")
    if proto != "tcp" or not port.isdigit():
        return True
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=0.2):
            return True
    except OSError:
        return False


def run(
    up: Up,
    *,
    stop: threading.Event | None = None,
    duration_s: float | None = None,
    banner: Sequence[str] = (),
) -> int:
    """Start, print the banner, watch until stop/duration/a child dies, shut down.

    Returns 0 on a requested stop, 1 if a child failed.
    """
    stop = stop or threading.Event()
    t0 = time.monotonic()
    try:
        try:
            up.start(stop)
        except StartError as exc:
            if stop.is_set():
                up.say("interrupted during start-up; stopping")
                return 0
            up.say(f"FAILED: {exc.child} did not come up: {exc.reason}")
            up.say("stopping everything")
            return 1
        up.say(f"all {len(up.children)} services ready in {time.monotonic() - t0:.1f} s")
        for line in banner:
            up.say(line)
        end = None if duration_s is None else time.monotonic() + duration_s
        while not stop.is_set():
            dead = up.exited()
            if dead:
                for name, code in dead:
                    up.say(f"FAILED: {name} exited with code {code}; stopping everything")
                return 1
            if end is not None and time.monotonic() >= end:
                up.say(f"--duration {duration_s:g} s reached; stopping")
                return 0
            stop.wait(0.2)
        up.say("stop requested; shutting down")
        return 0
    finally:
        up.shutdown()
