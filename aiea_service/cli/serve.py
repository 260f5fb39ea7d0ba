"""``aiea serve``: the coordinator (REST API, live events, dashboard) from ``api/``."""

from __future__ import annotations

import argparse

from .common import CliError


def cmd_serve(args: argparse.Namespace) -> int:
    try:
        from api.serve import ServeError, serve_from_args
    except ImportError as exc:
        raise CliError(f"the coordinator needs fastapi, uvicorn and pydantic-settings ({exc})") from None
    try:
        serve_from_args(args)  # checks the settings (bounds: one line naming the flag)
    except ServeError as exc:
        raise CliError(str(exc)) from None
    return 0
