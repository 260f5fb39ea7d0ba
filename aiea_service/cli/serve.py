"""``aiea serve``: the coordinator (REST API, live events, dashboard) from ``api/``."""

from __future__ import annotations

import argparse

from .common import CliError


def cmd_serve(args: argparse.Namespace) -> int:
    if not (0 <= args.port <= 65535) or args.max_concurrent < 1:
        raise CliError("--port must be 0-65535 and --max-concurrent >= 1")
    try:
        from api.serve import ServeError, serve
    except ImportError as exc:
        raise CliError(f"the coordinator needs fastapi and uvicorn ({exc})") from None
    if args.max_pending is not None and args.max_pending < 0:
        raise CliError("--max-pending must be >= 0")
    try:
        serve(args.host, args.port, args.archive, max_concurrent=args.max_concurrent, ray_cpus=args.ray_cpus,
              demo=args.demo, allowed_host=args.allowed_host, access_log=args.access_log,
              max_pending=args.max_pending)
    except ServeError as exc:
        raise CliError(str(exc)) from None
    return 0

