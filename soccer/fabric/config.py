"""Settings plumbing: one pydantic-settings class per service, env prefix `SOCCER_`.

Precedence (highest first): CLI options, environment (`SOCCER_...`), a TOML file
(`--config FILE`, the table named after the service or the top level), defaults.
Invalid values fail fast with a message naming the field.
"""

from __future__ import annotations

import json
import os
import sys
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TypeVar

from pydantic import ValidationError
from pydantic_settings import BaseSettings, SettingsConfigDict

from soccer.fabric.bus import DEFAULT_ENDPOINT

S = TypeVar("S", bound="ServiceSettings")


class ConfigError(SystemExit):
    """Raised (exit code 2) for a bad setting, with a readable message."""

    def __init__(self, message: str) -> None:
        print(f"configuration error: {message}", file=sys.stderr)
        super().__init__(2)
        self.message = message


class ServiceSettings(BaseSettings):
    """Fields every service has."""

    model_config = SettingsConfigDict(
        env_prefix="SOCCER_", extra="forbid", env_nested_delimiter="__",
        use_attribute_docstrings=True,  # a field's docstring is its --help text
    )

    connect: list[str] = [DEFAULT_ENDPOINT]
    """Zenoh endpoint to connect to (repeatable)."""
    instance: str = "0"
    """Instance name (liveliness key soccer/alive/{service}/{instance})."""
    log_level: str = "INFO"
    health_file: Path | None = None
    """Heartbeat file kept fresh while connected, for container healthchecks (the image
    sets /dev/shm/soccer-health; soccer/fabric/health.py); unset: none."""


def load_settings(
    cls: type[S], config_file: Path | None = None, section: str | None = None, **overrides: Any
) -> S:
    """Build settings: CLI overrides > env (`SOCCER_...`) > TOML file > defaults.

    `None` overrides (options not given) are ignored. The file's top-level keys apply, and
    those of the `[section]` table on top of them.
    """
    data: dict[str, Any] = {}
    if config_file is not None:
        try:
            raw = tomllib.loads(Path(config_file).read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ConfigError(f"cannot read config file {config_file}: {exc}") from None
        data.update({k: v for k, v in raw.items() if not isinstance(v, dict)})
        if section and isinstance(raw.get(section), dict):
            data.update(raw[section])
    given = {k: v for k, v in overrides.items() if v is not None and v != [] and v != ()}
    # pydantic-settings ranks init kwargs above the environment, so a file value is passed
    # only where the environment does not set that field
    from_env = _env_keys(cls)
    merged = {k: v for k, v in data.items() if k not in from_env} | given
    try:
        return cls(**merged)
    except ValidationError as exc:
        errs = "; ".join(
            ".".join(str(p) for p in e["loc"]) + ": " * bool(e["loc"])
            + e["msg"].removeprefix("Value error, ")
            for e in exc.errors()
        )
        raise ConfigError(f"{cls.__name__}: {errs}") from None


def settings_env(settings: ServiceSettings, fields: Iterable[str]) -> dict[str, str]:
    """The `SOCCER_*` variables that make a child process read `fields` of `settings` as
    they are here: strings as they are, numbers exactly (800.0 -> "800"), everything else
    (bools, lists) as JSON, which pydantic-settings parses back (`up` hands settings to
    its children this way)."""
    prefix = str(settings.model_config.get("env_prefix", "SOCCER_")).upper()
    data = settings.model_dump(mode="json", include=set(fields))
    out = {}
    for name, value in data.items():
        if isinstance(value, str):
            text = value
        elif isinstance(value, float) and value.is_integer():
            text = str(int(value))
        elif isinstance(value, int | float) and not isinstance(value, bool):
            text = repr(value)
        else:
            text = json.dumps(value)
        out[f"{prefix}{name.upper()}"] = text
    return out


def _env_keys(cls: type[ServiceSettings]) -> set[str]:
    """Fields of `cls` that the environment sets."""
    prefix = str(cls.model_config.get("env_prefix", "SOCCER_")).upper()
    present = {k.upper() for k in os.environ}
    return {name for name in cls.model_fields if f"{prefix}{name.upper()}" in present}
