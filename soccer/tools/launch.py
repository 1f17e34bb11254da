"""One process launcher: a `soccer-host ...` child with its environment and log, waited
for by its liveliness token, stopped with SIGTERM and then SIGKILL (docs/architecture.md §7).

Used by `soccer-host up` (soccer/tools/up.py), the benches that run services as processes
(soccer/tools/bench/) and the tests (tests/conftest.py `Proc`). Each child runs in its own
process group, so stopping it also stops whatever it started, and Ctrl-C in a terminal goes
to the parent only.

Output goes to a log file (`log_path`), or line by line to `on_line` (then also appended to
`log_path` if given); the last lines are kept either way for error messages (`output()`).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

REPO = Path(__file__).resolve().parents[2]


def cli_argv(args: Sequence[str], python: str = sys.executable) -> list[str]:
    """The argv of `soccer-host ARGS` run with this interpreter."""
    return [python, "-m", "soccer.tools.cli", *args]


def killpg(pgid: int, sig: int) -> None:
    """Signal a process group; a group that is gone already is not an error."""
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        pass


class Launched:
    """One child process (by default `soccer-host ARGS`), with this process's environment
    (or `base_env`) and `env` on top."""

    def __init__(
        self,
        args: Sequence[str],
        *,
        env: Mapping[str, str] | None = None,
        base_env: Mapping[str, str] | None = None,
        log_path: Path | None = None,
        on_line: Callable[[str], None] | None = None,
        argv: Sequence[str] | None = None,
        cwd: Path | None = REPO,
        preexec_fn: Callable[[], Any] | None = None,
        tail_lines: int = 25,
    ) -> None:
        self.args = list(args)
        self.argv = list(argv) if argv is not None else cli_argv(self.args)
        self.log_path = log_path
        self.tail: deque[str] = deque(maxlen=tail_lines)
        self.t_start = time.monotonic()
        self._log: IO[bytes] | None = None
        self.reader: threading.Thread | None = None
        self.killed = False  # it did not stop in time and got SIGKILL
        base = os.environ if base_env is None else base_env
        full_env = {**base, "PYTHONUNBUFFERED": "1", **(env or {})}
        if on_line is None and log_path is not None:
            self._log = open(log_path, "wb")  # noqa: SIM115 - closed in stop()
            out: Any = self._log
        else:
            out = subprocess.PIPE if on_line is not None else subprocess.DEVNULL
        self.proc: subprocess.Popen[bytes] = subprocess.Popen(
            self.argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=full_env, cwd=cwd, start_new_session=True, preexec_fn=preexec_fn,
        )
        if on_line is not None:
            assert self.proc.stdout is not None
            self.reader = threading.Thread(
                target=self._pump, args=(self.proc.stdout, on_line), daemon=True,
                name=f"log-{self.args[0] if self.args else self.argv[0]}",
            )
            self.reader.start()

    def _pump(self, stream: IO[bytes], on_line: Callable[[str], None]) -> None:
        log = open(self.log_path, "ab") if self.log_path else None  # noqa: SIM115
        try:
            for raw in iter(stream.readline, b""):
                if log:
                    log.write(raw)
                    log.flush()
                line = raw.decode(errors="replace").rstrip("\n")
                self.tail.append(line)
                on_line(line)
        finally:
            stream.close()
            if log:
                log.close()

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        """What the child wrote: its log file, or the last lines kept."""
        if self._log is not None and not self._log.closed:
            self._log.flush()
        if self.log_path is not None and self.log_path.exists():
            return self.log_path.read_text(errors="replace")
        return "\n".join(self.tail)

    def wait_alive(self, session: Any, key: str, timeout_s: float) -> bool:
        """Wait until `key` (its liveliness token) is live; False on timeout or if the
        child exits first."""
        from soccer.fabric import bus

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                return False
            step = min(0.5, max(0.05, deadline - time.monotonic()))
            if bus.wait_alive(session, key, timeout_s=step):
                return True
        return False

    def stop(self, timeout_s: float = 10.0, sig: int = signal.SIGTERM) -> int:
        """`sig` to the child's process group, SIGKILL after `timeout_s`, then SIGKILL to
        whatever is left in the group; returns the exit code."""
        if self.proc.poll() is None:
            killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.killed = True
                killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        killpg(self.proc.pid, signal.SIGKILL)  # anything left in its group
        if self.reader is not None:
            self.reader.join(2)
        if self._log is not None:
            self._log.close()
        return int(self.proc.returncode)
