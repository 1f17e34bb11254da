"""Every `soccer-host` command and flag that existed before the settings were generated
from the pydantic classes (docs/architecture.md §7) is still there.

The listing was taken from the CLI as it stood before the change; a flag may be added,
never lost. `test_every_setting_has_its_option` checks the other direction for the
services: each settings field is reachable from the command line.
"""

from __future__ import annotations

from typing import Any

import typer.main

from soccer.tools.cli import app

BEFORE: dict[str, str] = {
    '(root)': '--install-completion --log-level --show-completion',
    'bench': '',
    'bench camera': (
        '--delay-ms --fps --frames --height --json --live --no-live --no-publish --no-shm '
        '--noise-mode --publish --robots --seconds --shm --width'
    ),
    'bench control': '--delay-ms --json --repeat --robots',
    'bench live': (
        '--control-args --controller --delays-ms --height --json --no-offline --offline '
        '--radio-tick-ms --repeats --timeout --verbose --width'
    ),
    'bench loop': (
        '--align --cmd-express --floor --json --nice --no-align --no-cmd-express '
        '--no-floor --no-pin --pin --rate --robots --rt --seconds --sweep --trigger'
    ),
    'bench radio': '--fuzz --json --rate --robots --seconds --tick-ms',
    'bench vision': '--accuracy-frames --frames --json --seed',
    'bench vision-live': '--delay-ms --fps --json --noise-deg --noise-mm --robots --seconds',
    'bench web': '--clients --json --puts --rate --robots --seconds',
    'control': (
        '--actuation-delay-ms --align --cmd-express --config --connect --controller '
        '--delay-ms --duration --instance --no-align --no-cmd-express --no-telemetry '
        '--period-ms --robots --stale-ms --telemetry --trigger'
    ),
    'experiment': (
        '--ablation --actuation-delay-ms --actuation-known --actuation-unknown '
        '--camera-fps --cmd-loss --control-period-ms --controllers --delays-ms --goal '
        '--json --no-ablation --no-sweep --noise-deg --noise-mm --plant-hz --plot '
        '--ref-accel --ref-speed --seed --seeds --settle-s --slip --start --sweep'
    ),
    'health': '--connect --instance --service --timeout',
    'radio': (
        '--coalesce-ms --config --connect --duration --fault-seed --faults --instance '
        '--key-hex --link --robots --send --stale-ms --tick-ms'
    ),
    'record': '--connect --duration --frames --no-frames',
    'replay': '--connect --duration --speed',
    'router': '--duration --listen',
    'schemas': '--out',
    'simbot': (
        '--ball --blur --camera --camera-fps --config --connect --delay-ms --duration '
        '--faults --height --instance --key-hex --no-camera --no-shm --noise-deg '
        '--noise-mm --noise-mode --physics-hz --pixel-noise --radio --robots --seed --shm '
        '--slip --start --watchdog-ms --width'
    ),
    'up': (
        '--args --camera --data-dir --delay-ms --dry-run --duration --host --listen '
        '--log-dir --no-camera --port --radio-port --record --robots --start-timeout'
    ),
    'vision': (
        '--aruco-dict --calibration --camera --colors --config --connect --duration --fps '
        '--loop --marker --min-confidence --no-loop --source'
    ),
    'vision calibrate-colors': '--bits --gain-max --gain-min --image --mask --out --samples',
    'vision calibrate-field': '--intrinsics --no-virtual --out --point --points --size --virtual',
    'vision calibrate-intrinsics': '--out --pattern --spacing',
    'web': (
        '--config --connect --cors-origin --db --duration --host --instance --port '
        '--robots'
    ),
}


def cli_flags() -> dict[str, set[str]]:
    """Every command path -> the option names it takes (both halves of --x/--no-x)."""
    out: dict[str, set[str]] = {}

    def walk(cmd: Any, path: list[str]) -> None:
        out[" ".join(path) or "(root)"] = {
            o
            for p in cmd.params
            if getattr(p, "param_type_name", "") == "option"
            for o in (*p.opts, *p.secondary_opts)
        }
        for name, sub in getattr(cmd, "commands", {}).items():
            walk(sub, [*path, name])

    walk(typer.main.get_command(app), [])
    return out


def test_every_command_and_flag_is_still_there() -> None:
    now = cli_flags()
    missing_cmds = sorted(set(BEFORE) - set(now))
    assert not missing_cmds, f"commands lost: {missing_cmds}"
    lost = {c: sorted(set(f.split()) - now[c]) for c, f in BEFORE.items()}
    assert not {c: f for c, f in lost.items() if f}, lost


SERVICES = {  # command -> (settings class path, fields that are not options of it)
    "control": ("soccer.control.service:ControlSettings", ()),
    "radio": ("soccer.radio.service:RadioSettings", ()),
    "simbot": ("soccer.simbot.service:SimbotSettings", ()),
    "vision": ("soccer.vision.service:VisionSettings", ("instance",)),
    "web": ("soccer.web.service:WebSettings", ("api_token",)),
}


def _cls(path: str) -> Any:
    import importlib

    mod, name = path.split(":")
    return getattr(importlib.import_module(mod), name)


def test_every_setting_has_its_option() -> None:
    from soccer.tools.cli.options import NOT_OPTIONS, flag_of

    now = cli_flags()
    renamed = {"web": {"cors_origins": "--cors-origin"}}
    for command, (path, skipped) in SERVICES.items():
        cls = _cls(path)
        want = {
            flag_of(f, renamed.get(command))
            for f in cls.model_fields
            if f not in NOT_OPTIONS and f not in skipped
        }
        assert want <= now[command], (command, sorted(want - now[command]))
    assert "--goal-tol-m" in now["control"]


def test_generated_options_reach_the_settings_with_env_and_file_below_them(
    tmp_path: Any, monkeypatch: Any
) -> None:
    from typer.testing import CliRunner

    from soccer.control.service import ControlSettings
    from soccer.tools.cli.options import duration_option, service_command

    got: dict[str, Any] = {}
    probe = typer.Typer()

    @service_command(probe.command("control"), ControlSettings, "control",
                     extra=[duration_option()])
    def control(settings: ControlSettings, duration: float | None) -> None:
        got["settings"], got["duration"] = settings, duration

    cfg = tmp_path / "s.toml"
    cfg.write_text('stale_ms = 111.0\n[control]\ncontroller = "pid"\ndelay_ms = 900.0\n')
    monkeypatch.setenv("SOCCER_DELAY_MS", "300")
    monkeypatch.setenv("SOCCER_PERIOD_MS", "20")
    r = CliRunner().invoke(probe, [
        "--goal-tol-m", "0.05", "--no-align", "--connect", "tcp/a:1", "--connect", "tcp/b:2",
        "--period-ms", "10", "--config", str(cfg), "--duration", "2.5",
    ])
    assert r.exit_code == 0, r.output
    s = got["settings"]
    assert (s.goal_tol_m, s.align, s.connect) == (0.05, False, ["tcp/a:1", "tcp/b:2"])
    assert s.period_ms == 10.0  # option over env
    assert s.delay_ms == 300.0  # env over file
    assert (s.controller, s.stale_ms) == ("pid", 111.0)  # file over defaults
    assert got["duration"] == 2.5
    bad = CliRunner().invoke(probe, ["--robots", "0-99"])
    assert bad.exit_code == 2 and "robot ids must be 0..31" in bad.output, bad.output
