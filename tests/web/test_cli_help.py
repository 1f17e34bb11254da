"""Every command's --help shows its option help as written (issue 14 item 8: Rich markup
ate "[web]" from "TOML file ([web] table)")."""

from __future__ import annotations

import re

import typer
from typer.testing import CliRunner

from soccer.tools.cli import app


def _commands(group, prefix: tuple[str, ...] = ()):
    """(path, command) of every leaf command (typer may vendor its own click)."""
    ctx = type(group).context_class(group) if hasattr(group, "context_class") else None
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        if hasattr(cmd, "list_commands"):
            yield from _commands(cmd, (*prefix, name))
        elif cmd is not None:
            yield (*prefix, name), cmd


def test_every_bracketed_help_text_survives():
    root = typer.main.get_command(app)
    assert hasattr(root, "list_commands")
    runner = CliRunner()
    checked = 0
    for path, cmd in _commands(root):
        out = runner.invoke(app, [*path, "--help"], terminal_width=400,
                            env={"COLUMNS": "400", "TERMINAL_WIDTH": "400"})  # fmt: skip
        assert out.exit_code == 0, (path, out.output)
        flat = " ".join(out.output.split())
        for p in cmd.params:
            text = (getattr(p, "help", None) or "").replace("\\[", "[")  # Rich's escape
            for token in re.findall(r"\[[^\]]*\]", text):
                assert token in flat, (path, p.name, token)
                checked += 1
        assert "\\[" not in flat, path
    assert checked >= 5  # [web], [radio], [simbot], [control], defaults ...


def test_web_help_names_its_toml_table():
    out = CliRunner().invoke(app, ["web", "--help"], terminal_width=200)
    assert "[web] table)" in " ".join(out.output.split())
