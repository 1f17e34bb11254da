"""docker-compose.yml: valid, pinned, and every service's command + environment comes up.

No Docker engine runs here, so each compose service is run as a local process with
its own command line and environment; only what a container network would provide
is substituted: the router hostname and ports (free loopback ports), the data volume
(a temp dir) and the devices (a pty for the serial radio, a video file for the
camera), and the image's heartbeat file (a temp file per service). The real thing, in
a Docker engine: tests/tools/test_compose_engine.py.
"""

from __future__ import annotations

import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from soccer.tools import up_plan
from soccer.tools.launch import Launched
from tests.conftest import REPO, Proc, free_port, wait_until

COMPOSE = REPO / "docker-compose.yml"
DOCKERFILE = REPO / "Dockerfile"
_VAR = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)(?:(:?[-?])([^}]*))?\}")


def interpolate(value: Any, env: dict[str, str]) -> Any:
    """Compose's `${VAR}`, `${VAR:-default}`, `${VAR-default}` interpolation."""
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if not isinstance(value, str):
        return value

    def sub(m: re.Match[str]) -> str:
        name, op, arg = m.group(1), m.group(2), m.group(3) or ""
        val = env.get(name)
        if op in (":-",) and not val:
            return arg
        if op == "-" and val is None:
            return arg
        if op in (":?", "?") and not val:
            raise ValueError(f"{name} required: {arg}")
        return val or ""

    return _VAR.sub(sub, value).replace("$$", "$")


def load_compose(env: dict[str, str] | None = None) -> dict[str, Any]:
    doc = yaml.safe_load(COMPOSE.read_text())
    return interpolate(doc, env or {})


def services() -> dict[str, dict[str, Any]]:
    return load_compose()["services"]


def test_compose_structure_pins_and_profiles() -> None:
    svc = services()
    # the router is the project's own (`soccer-host router`), from the project image: the
    # eclipse-zenoh version the services use, and no registry image to pull
    assert svc["router"]["image"] == f"soccer-host:{importlib.metadata.version('soccer-host')}"
    assert svc["router"]["command"] == ["router", "--listen", "tcp/0.0.0.0:7447"]
    assert svc["router"]["build"] == {"context": ".", "network": "host"}
    assert {n for n, s in svc.items() if "sim" in s.get("profiles", [])} == {
        "simbot", "radio-sim", "vision-sim",
    }
    assert {n for n, s in svc.items() if "hw" in s.get("profiles", [])} == {"radio-hw", "vision-hw"}
    assert svc["radio-hw"]["environment"]["SOCCER_LINK"].startswith("serial:///dev/ttyUSB0")
    assert svc["radio-hw"]["devices"] == ["/dev/ttyUSB0:/dev/ttyUSB0"]
    assert svc["vision-hw"]["devices"] == ["/dev/video0:/dev/video0"]
    # long syntax: a missing ./calibration is an error, not an empty root-owned directory
    assert svc["vision-hw"]["volumes"] == [
        {"type": "bind", "source": "./calibration", "target": "/calibration", "read_only": True}
    ]
    assert (REPO / "calibration").is_dir()
    assert svc["simbot"]["environment"]["SOCCER_SHM"] == "false"  # no SHM across containers
    for name, s in svc.items():
        assert "healthcheck" in s, f"{name} has no healthcheck"
        # cheap: a shell test of the heartbeat file's age, no Python started per check
        test = s["healthcheck"]["test"]
        assert test[0] == "CMD-SHELL" and "$SOCCER_HEALTH_FILE" in test[1], name
        assert s["restart"] == "unless-stopped"
        assert not re.search(r"^VOLUME", DOCKERFILE.read_text(), re.M)  # no anonymous volumes
        if name == "router":
            continue
        assert s["depends_on"]["router"]["condition"] == "service_healthy"
        assert s["environment"]["SOCCER_CONNECT"] == '["tcp/router:7447"]'
        assert all(k.startswith("SOCCER_") for k in s["environment"])


def test_compose_runs_the_same_command_lines_as_up() -> None:
    """Both run `soccer-host <service>` with SOCCER_* settings of the same names."""
    svc = services()
    plan = {c.name: c for c in up_plan.plan(up_plan.UpOptions())}
    for name, s in svc.items():
        if name == "router":
            continue
        base = name.split("-")[0]
        assert base in plan, f"compose service {name} is not in up's process set"
        assert tuple(s["command"]) == plan[base].args
        assert set(plan[base].env) <= set(s["environment"]) | {"SOCCER_LOG_LEVEL"}, name
    assert set(plan) - {"router"} <= {n.split("-")[0] for n in svc}


def test_compose_variables_are_real_settings() -> None:
    from tests.tools.test_up import settings_fields

    for name, s in services().items():
        if name == "router":
            continue
        fields = settings_fields(name.split("-")[0])
        for var in s["environment"]:
            assert var[len("SOCCER_"):].lower() in fields, f"{name}: no setting for {var}"


@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="docker-compose not installed")
def test_docker_compose_config_validates() -> None:
    out = subprocess.run(
        ["docker-compose", "-f", str(COMPOSE), "--profile", "sim", "--profile", "hw", "config"],
        capture_output=True, text=True, timeout=60, cwd=REPO,
        env={**os.environ, "SOCCER_API_TOKEN": "validate"},
    )
    assert out.returncode == 0, out.stderr
    resolved = yaml.safe_load(out.stdout)["services"]
    assert set(resolved) == set(services())
    assert resolved["web"]["environment"]["SOCCER_API_TOKEN"] == "validate"
    assert resolved["control"]["environment"] == services()["control"]["environment"]


# ---- every service as a local process -------------------------------------------------


def _video_file(path: Path) -> Path:
    """A few rendered frames of the virtual camera, written as a video file."""
    import cv2
    import numpy as np

    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (320, 256))
    rng = np.random.default_rng(0)
    for _ in range(30):
        out.write(rng.integers(0, 255, (256, 320, 3), dtype=np.uint8))
    out.release()
    return path


class Localiser:
    """Maps a compose service's environment onto this machine."""

    def __init__(self, tmp: Path) -> None:
        self.router_port = free_port()
        self.udp_port = free_port()
        self.web_port = free_port()
        self.tmp = tmp
        self.master, slave = os.openpty()
        self.pty = os.ttyname(slave)
        self._slave = slave
        self.video = _video_file(tmp / "camera.avi")
        self.calibration = tmp / "calibration"
        self.calibration.mkdir()
        subprocess.run(
            [sys.executable, "-m", "soccer.tools.cli", "vision", "calibrate-field", "--virtual",
             "--size", "320x256", "--out", str(self.calibration / "camera.json")],
            check=True, capture_output=True, timeout=60, cwd=REPO,
        )

    def env(self, name: str, env: dict[str, str]) -> dict[str, str]:
        out = {}
        for k, v in env.items():
            v = "" if v is None else str(v)
            v = v.replace("router:7447", f"127.0.0.1:{self.router_port}")
            v = v.replace("simbot:47300", f"127.0.0.1:{self.udp_port}")
            v = v.replace("0.0.0.0:47300", f"127.0.0.1:{self.udp_port}")
            v = v.replace("/dev/ttyUSB0", self.pty)
            v = v.replace("device:0", f"file:{self.video}")
            v = v.replace("/calibration/", f"{self.calibration}/")
            if k == "SOCCER_PORT":
                v = str(self.web_port)
            if k == "SOCCER_DB":
                v = str(self.tmp / "goals.sqlite3")
            out[k] = v
        out["SOCCER_HEALTH_FILE"] = str(self.tmp / f"{name}.health")  # the image's ENV
        if name == "web":
            out["SOCCER_API_TOKEN"] = "compose-test-token"  # what .env provides
        if name == "vision-hw":  # the video file stands in for /dev/video0: play it like a camera
            out.update(SOCCER_FPS="10", SOCCER_LOOP="true")
        if name == "simbot":  # a lighter virtual camera on this shared machine
            out.update(SOCCER_WIDTH="320", SOCCER_HEIGHT="256", SOCCER_CAMERA_FPS="15")
        return out

    def close(self) -> None:
        os.close(self.master)
        os.close(self._slave)


@pytest.fixture
def local(tmp_path: Path) -> Iterator[Localiser]:
    loc = Localiser(tmp_path)
    yield loc
    loc.close()


def _clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if not k.startswith("SOCCER_")}


@pytest.mark.slow
def test_every_compose_service_comes_up_locally(local: Localiser, tmp_path: Path) -> None:
    from soccer.fabric import bus

    svc = services()
    started: dict[str, Proc] = {}
    router = Proc(
        ["router", "--listen", f"tcp/127.0.0.1:{local.router_port}"], tmp_path / "router.log"
    )
    session = None

    def start(name: str) -> Proc:
        s = svc[name]
        env = {**_clean_env(), **local.env(name, s["environment"])}
        p = _Proc(list(s["command"]), tmp_path / f"{name}.log", env)
        started[name] = p
        return p

    def token(name: str) -> str:
        return f"soccer/alive/{svc[name]['command'][0]}/0"

    def healthy(name: str) -> bool:
        """The compose healthcheck's shell command, with the service's environment."""
        env = {**_clean_env(), **local.env(name, svc[name]["environment"])}
        test = svc[name]["healthcheck"]["test"]
        r = subprocess.run(["sh", "-c", test[1]], env=env, capture_output=True, timeout=60)
        return r.returncode == 0

    try:
        session = bus.open_session([f"tcp/127.0.0.1:{local.router_port}"])
        assert bus.wait_alive(session, up_plan.ROUTER_ALIVE, timeout_s=30)
        waves = [
            ["simbot", "control", "web"],
            ["radio-sim", "vision-sim"],
        ]
        def wait_up(name: str) -> None:
            ok = wait_until(
                lambda: bool(bus.alive_tokens(session, token(name), 0.5))
                or not started[name].alive(),
                60, 0.2,
            )
            assert ok and started[name].alive(), (
                f"{name} did not come up:\n{started[name].output()[-3000:]}"
            )

        for wave in waves:
            for name in wave:
                start(name)
            for name in wave:
                wait_up(name)
        for name in ["control", "web", "simbot", "radio-sim", "vision-sim"]:
            assert wait_until(lambda n=name: healthy(n), 10, 0.5), f"healthcheck of {name} failed"
        # the hardware profile replaces radio and vision: stop the sim ones first
        for name in ["radio-sim", "vision-sim"]:
            started[name].stop()
            assert wait_until(lambda n=name: not bus.alive_tokens(session, token(n), 0.5), 15)
        for name in ["radio-hw", "vision-hw"]:
            start(name)
            wait_up(name)
    finally:
        for p in reversed(list(started.values())):
            p.stop()
        if session is not None:
            session.close()
        router.stop()


class _Proc(Proc):
    """A Proc with an exact environment (the compose service's, not ours)."""

    def __init__(self, args: list[str], log_path: Path, env: dict[str, str]) -> None:
        Launched.__init__(self, args, env=env, base_env={}, log_path=log_path)
