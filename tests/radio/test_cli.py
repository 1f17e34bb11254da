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


def test_a_device_that_is_not_a_serial_port_fails_once_naming_it(tmp_path) -> None:  # noqa: ANN001
    # issue 13: the hw profile with a wrong device looped on "Could not configure port:
    # (25, 'Inappropriate ioctl for device')" without naming it; a non-tty is a bad setting
    dev = tmp_path / "ttyUSB0"
    dev.write_bytes(b"")
    p = subprocess.run([sys.executable, "-m", "soccer.tools.cli", "radio", "--link",
                        f"serial://{dev}?baud=1000000"], cwd=REPO, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("configuration error: "), p.stderr
    assert str(dev) in lines[0] and "not" in lines[0] and "serial port" in lines[0]
