"""The coordinator's settings: one class read from flags, ``AIEA_*`` environment variables and defaults.

``aiea serve`` and ``python -m api.serve`` take the same flags, derived here from :class:`Settings`:
each field is a flag and an environment variable (``max_pending`` is ``--max-pending`` and
``AIEA_MAX_PENDING``). A flag wins over its variable, which wins over the default, except that
``--allowed-host NAME`` (repeatable) adds to the names of ``AIEA_ALLOWED_HOSTS`` (comma-separated).
Two variables keep the names they had before this class: the token is ``AIEA_API_TOKEN`` and the Ray
cluster Ray's own ``RAY_ADDRESS``. Tests build a ``Settings(archive=..., token=...)`` directly.

This module imports nothing heavy: ``aiea --help`` builds the serve command's flags from it.
"""

from __future__ import annotations

import argparse
import types
import typing
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, ValidationError, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

ENV_PREFIX = "AIEA_"


class Settings(BaseSettings):
    """Everything `aiea serve` can be told (docs/api-contract.md gives the limits' meaning)."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, env_ignore_empty=True, extra="ignore",
                                      populate_by_name=True, frozen=True)

    host: str = Field("127.0.0.1", description="interface to bind (default 127.0.0.1: this machine only)")
    port: int = Field(8000, ge=0, le=65535, description="TCP port (default 8000; 0: any free one, the URL printed "
                                                        "says which)")
    archive: Path = Field(Path("aiea-runs"), description="run archive folder (default ./aiea-runs)")
    token: str | None = Field(None, validation_alias="AIEA_API_TOKEN", repr=False,
                              json_schema_extra={"flag": None},  # no flag: a command line is world-readable
                              description="API token of POSTs (default: generated at start and printed)")
    token_file: Path | None = Field(None, description="read the API token from this file (first line; keep it "
                                                      "private, e.g. chmod 600) instead of AIEA_API_TOKEN")
    max_concurrent: int = Field(2, ge=1, description="runs driven at once (default 2; the rest wait, pending)")
    max_pending: int = Field(32, ge=0, description="runs that may wait for a slot (default 32; more: 429)")
    ray_address: str | None = Field(None, validation_alias="RAY_ADDRESS",
                                    description="the Ray cluster to join, host:6379 (default: a private local Ray)")
    ray_cpus: int | None = Field(None, ge=1, description="CPUs of the private local Ray (default: all)")
    demo: bool = Field(False, description="launch a short demo run (Walker-v0, 8 evaluations) to watch at start")
    allowed_hosts: Annotated[tuple[str, ...], NoDecode] = Field(
        (), json_schema_extra={"flag": "--allowed-host", "metavar": "NAME"},
        description="a Host name clients use besides loopback and IP addresses (repeatable; comma-separated in "
                    "the variable; '*.example.org' for subdomains)")
    access_log: bool = Field(False, description="log every request (off by default: event-stream URLs may carry "
                                                "?token=)")
    # limits (429 beyond each; docs/api-contract.md)
    max_body_size: int = Field(64 * 1024, ge=1, description="request body bytes (default 64 KiB; more: 413)")
    max_streams: int = Field(256, ge=1, description="open event streams (default 256)")
    max_streams_per_client: int = Field(32, ge=1, description="open event streams per client address (default 32)")
    frame_jobs: int = Field(4, ge=1, description="animations computed on Ray at once (default 4)")
    frame_queue: int = Field(64, ge=1, description="animations computing or waiting (default 64)")
    max_connections: int = Field(1024, ge=16, le=1_000_000, description="open client connections (default 1024, "
                                 "lowered to leave 512 descriptors free; more: 503 and closed)")
    header_timeout_s: float = Field(10.0, gt=0, le=600, description="seconds a connection may take to send its "
                                    "request's headers (default 10; then it is closed)")
    auth_failures_per_client: int = Field(10, ge=1, description="failed token checks per client address per minute "
                                          "(default 10; more: 429)")
    auth_failures_total: int = Field(100, ge=1, description="failed token checks per minute from all clients "
                                     "(default 100; more: 429)")
    worker_threads: int = Field(4, ge=1, le=256, description="threads for blocking reads (default 4; a flood "
                                "waits its turn, /api/health does not)")
    orphan_check_s: float = Field(30.0, gt=0, le=3600, description="seconds between looks for runs whose writer "
                                  "died (another coordinator's crash; default 30)")
    poll_s: float = Field(0.5, gt=0, le=60, description="seconds between event-stream looks at the archive "
                                                        "(default 0.5)")
    keepalive_s: float = Field(15.0, gt=0, le=3600, description="seconds between event-stream keep-alive "
                                                                "comments (default 15)")

    @field_validator("token", "ray_address", mode="before")
    @classmethod
    def _blank_is_unset(cls, value: Any) -> Any:
        if isinstance(value, str):
            value = value.strip()
            return value or None
        return value

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _names(cls, value: Any) -> Any:
        if isinstance(value, str):  # the variable: comma-separated
            value = value.split(",")
        if isinstance(value, list | tuple):
            return tuple(n.strip() for n in value if isinstance(n, str) and n.strip())
        return value


def env_name(field: str) -> str:
    """The environment variable of a setting (``AIEA_`` + its name, or the alias it kept)."""
    alias = Settings.model_fields[field].validation_alias
    return alias if isinstance(alias, str) else ENV_PREFIX + field.upper()


def flag_name(field: str) -> str | None:
    """The flag of a setting; None for one that has none (the token: read from a variable or a file)."""
    extra = Settings.model_fields[field].json_schema_extra or {}
    if "flag" in extra and extra["flag"] is None:
        return None
    return extra.get("flag") or "--" + field.replace("_", "-")


TOKEN_ENV = env_name("token")
HOSTS_ENV = env_name("allowed_hosts")


def _scalar(annotation: Any) -> Any:
    """``int`` of ``int | None`` (flags carry one value; Settings validates it)."""
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        (annotation,) = [a for a in typing.get_args(annotation) if a is not type(None)]
    return annotation


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """One flag per setting, help saying its variable. Every default is None (absent), so that an unset flag
    leaves the variable or the default in force; Settings checks the values (:func:`from_args`)."""
    parser.add_argument("--token", dest="_token_flag", default=None, help=argparse.SUPPRESS,
                        action=_NoTokenFlag)
    for name, field in Settings.model_fields.items():
        if flag_name(name) is None:
            continue
        extra = field.json_schema_extra or {}
        help_ = f"{field.description} [{env_name(name)}]"
        kind = _scalar(field.annotation)
        if kind is bool:
            parser.add_argument(flag_name(name), dest=name, action="store_true", default=None, help=help_)
        elif typing.get_origin(kind) is tuple:
            parser.add_argument(flag_name(name), dest=name, action="append", default=None,
                                metavar=extra.get("metavar"), help=help_)
        else:  # str for paths too: the parsed value is what the command line said
            parser.add_argument(flag_name(name), dest=name, type=kind if kind in (int, float) else str,
                                default=None, metavar=extra.get("metavar"), help=help_)


class _NoTokenFlag(argparse.Action):
    """``--token T`` is refused: any user of the machine reads a command line in /proc/PID/cmdline."""

    def __call__(self, parser, namespace, values, option_string=None):
        parser.error("--token is not accepted (a command line is readable by every user of the machine): put the "
                     "token in a file only you can read and pass --token-file FILE, or set AIEA_API_TOKEN")


class SettingsError(ValueError):
    """A setting out of its bounds: one line naming the flag and its variable."""


def from_args(args: argparse.Namespace) -> Settings:
    """The settings of a parsed command line (:func:`add_arguments`), the environment filling the rest."""
    given = {n: getattr(args, n) for n in Settings.model_fields if getattr(args, n, None) is not None}
    extra_hosts = tuple(given.pop("allowed_hosts", ()))
    try:
        settings = Settings(**given)
    except ValidationError as exc:
        raise SettingsError(describe(exc)) from None
    if settings.token_file is not None:
        settings = settings.model_copy(update={"token": read_token_file(settings.token_file)})
    if extra_hosts:
        return settings.model_copy(update={"allowed_hosts": (*settings.allowed_hosts, *extra_hosts)})
    return settings


def read_token_file(path: Path) -> str:
    """The token in ``path`` (its first line, stripped); SettingsError naming the flag if it cannot be used."""
    where = f"{flag_name('token_file')} ({env_name('token_file')})"
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SettingsError(f"{where}: cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    token = text.strip().splitlines()[0].strip() if text.strip() else ""
    if len(token) < 16:
        raise SettingsError(f"{where}: {path} holds no token of at least 16 characters")
    return token


def describe(exc: ValidationError) -> str:
    """``--port (AIEA_PORT): Input should be less than or equal to 65535`` for each bad setting."""
    parts = []
    for e in exc.errors():
        loc = str(e["loc"][0]) if e["loc"] else ""
        field = next((n for n in Settings.model_fields if loc in (n, env_name(n))), None)
        flag = flag_name(field) if field else None
        where = (f"{flag} ({env_name(field)})" if flag else env_name(field)) if field else loc
        parts.append(f"{where}: {e['msg']}")
    return "; ".join(parts)
