"""Command-line options generated from a service's settings class (docs/architecture.md §7).

Each field of a `ServiceSettings` subclass becomes one option: `--field-name` (or the name in
`flags`), typed after the field (`--x/--no-x` for a bool, repeatable for a list), with the
field's docstring and default as help. Options not given are `None` and do not override the
environment or the `--config` file; `load_settings` (soccer/fabric/config.py) validates the
result once, so a bad value fails the same way from the command line, the environment and
the file.
"""

from __future__ import annotations

import inspect
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, TypeVar

import typer
from pydantic import SecretStr
from pydantic.fields import FieldInfo

from soccer.fabric.config import ServiceSettings, load_settings

S = TypeVar("S", bound=ServiceSettings)

NOT_OPTIONS: Mapping[str, str] = {
    "log_level": "the root option `soccer-host --log-level` (or SOCCER_LOG_LEVEL)",
}
"""Fields every service has that are deliberately not per-command options, and why."""


def _escape(text: str) -> str:
    """Help text for typer's rich markup: a literal `[table]` stays visible."""
    return text.replace("[", "\\[")


def _optional(annotation: Any) -> tuple[Any, bool]:
    """(the non-None type, whether None was allowed) of a field annotation."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return annotation, False


def cli_type(field: FieldInfo) -> Any:
    """The type typer parses the option as (pydantic then validates it)."""
    base, _ = _optional(field.annotation)
    if typing.get_origin(base) is Literal:
        return str
    if typing.get_origin(base) is list:
        return list[str]
    if base in (bool, int, float, str, Path):
        return base
    raise TypeError(f"no command-line type for {field.annotation!r}")


def flag_of(name: str, flags: Mapping[str, str] | None = None) -> str:
    return (flags or {}).get(name, "--" + name.replace("_", "-"))


def help_of(field: FieldInfo) -> str:
    base, _ = _optional(field.annotation)
    text = " ".join((field.description or "").split())
    if len(text) > 160 and ". " in text[40:]:  # a long docstring: its first sentence
        text = text[: 40 + text[40:].index(". ") + 1]
    parts = [text]
    if typing.get_origin(base) is Literal:
        parts.append("One of " + ", ".join(str(a) for a in typing.get_args(base)) + ".")
    default = field.get_default(call_default_factory=True)
    if default not in (None, "", []) and not isinstance(default, SecretStr):
        shown = f"{default:g}" if isinstance(default, float) else str(default)
        parts.append(f"[default: {shown}]")
    return _escape(" ".join(p for p in parts if p))


def option_fields(cls: type[ServiceSettings], skip: Sequence[str] = ()) -> dict[str, FieldInfo]:
    """The fields of `cls` that are command-line options."""
    return {
        name: f
        for name, f in cls.model_fields.items()
        if name not in NOT_OPTIONS and name not in skip
        and _optional(f.annotation)[0] is not SecretStr
    }


def settings_parameters(
    cls: type[ServiceSettings],
    flags: Mapping[str, str] | None = None,
    skip: Sequence[str] = (),
) -> list[inspect.Parameter]:
    """One keyword parameter (a typer option) per option field of `cls`."""
    params = []
    for name, f in option_fields(cls, skip).items():
        t = cli_type(f)
        flag = flag_of(name, flags)
        if t is bool:
            decls = [f"{flag}/--no-{flag[2:]}"]
        else:
            decls = [flag]
        default: list[Any] | None
        if typing.get_origin(t) is list:
            default, annotation = [], t
        else:
            default, annotation = None, t | None
        params.append(inspect.Parameter(
            name, inspect.Parameter.KEYWORD_ONLY, annotation=annotation,
            default=typer.Option(default, *decls, help=help_of(f), show_default=False),
        ))
    return params


def service_command(
    register: Callable[..., Callable[[Callable[..., Any]], Any]],
    cls: type[S],
    section: str,
    *,
    flags: Mapping[str, str] | None = None,
    skip: Sequence[str] = (),
    extra: Sequence[inspect.Parameter] = (),
    subcommands: bool = False,
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: `body(settings, **extra)` becomes a typer command whose options are the
    settings fields, `--config FILE` (the `[section]` table) and the `extra` parameters.

    `register` is what registers the command (`app.command("name")`, or a group's
    `callback(...)` with `subcommands=True`: then the body runs only when no subcommand is
    given)."""
    fields = option_fields(cls, skip)

    def decorate(body: Callable[..., Any]) -> Callable[..., Any]:
        def command(**kwargs: Any) -> Any:
            ctx = kwargs.pop("ctx", None)
            if subcommands and ctx is not None and ctx.invoked_subcommand is not None:
                return None
            config = kwargs.pop("config")
            given = {k: kwargs.pop(k) for k in list(kwargs) if k in fields}
            settings = load_settings(cls, config, section=section, **given)
            return body(settings, **kwargs)

        params = settings_parameters(cls, flags, skip)
        params.append(inspect.Parameter(
            "config", inspect.Parameter.KEYWORD_ONLY, annotation=Path | None,
            default=typer.Option(None, "--config", help=_escape(
                f"TOML settings file (its top level and a [{section}] table)")),
        ))
        params.extend(extra)
        if subcommands:
            params.insert(0, inspect.Parameter(
                "ctx", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=typer.Context))
        command.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
        command.__name__ = body.__name__
        command.__doc__ = body.__doc__
        register(command)
        return body

    return decorate


def duration_option(help: str = "stop after this many seconds") -> inspect.Parameter:
    """The `--duration SECONDS` every service command takes."""
    return inspect.Parameter(
        "duration", inspect.Parameter.KEYWORD_ONLY, annotation=float | None,
        default=typer.Option(None, "--duration", help=help),
    )
