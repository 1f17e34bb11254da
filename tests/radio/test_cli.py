"""CLI input errors: a clear message and exit code 2, nothing started."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import REPO


@pytest.mark.parametrize(
    "args, needle",
    [
        (["radio", "--link", "tcp://127.0.0.1:1"], "unknown link scheme"),
        (["radio", "--link", "udp://127.0.0.1:9", "--robots", "40"], "robot ids must be 0..31"),
        (["radio", "--link", "udp://127.0.0.1:9", "--faults", "loss=2"], "not a probability"),
        (["simbot", "--robots", "1", "--start", "1,2"], "is not x,y,deg"),
    ],
)
def test_bad_options_fail_clearly(args: list[str], needle: str) -> None:
    p = subprocess.run([sys.executable, "-m", "soccer.tools.cli", *args], cwd=REPO,
                       capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert needle in p.stderr, p.stderr
