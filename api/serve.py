"""``aiea serve``: the coordinator and its dashboard on uvicorn.

Binds 127.0.0.1 by default (the API can launch CPU-hours of work: exposing it is a decision to
make explicitly with ``host``). The socket is bound before uvicorn starts, so the printed URL
carries the real port even with ``port=0``; the URL includes ``?token=``, which the dashboard
keeps in localStorage and sends as the Bearer header of its POSTs.
"""

from __future__ import annotations

import argparse
import logging
import socket
import sys
from pathlib import Path
from typing import TextIO

import uvicorn

from aiea_service.archive import default_root
from aiea_service.config import RunConfig

from .app import create_app

DEMO_CONFIG = dict(task="Walker-v0", algorithm="aiea", pop_size=4, max_evals=8, ppo_updates=10)


def dashboard_url(host: str, port: int, token: str, run_id: str | None = None) -> str:
    """The page to open: ``http://HOST:PORT/?token=...`` (plus ``#/runs/<id>`` for one run)."""
    shown = {"": "127.0.0.1", "0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host)
    if ":" in shown:
        shown = f"[{shown}]"
    url = f"http://{shown}:{port}/?token={token}"
    return url + (f"#/runs/{run_id}" if run_id else "")


def bind(host: str, port: int) -> socket.socket:
    family, kind, proto, _, addr = socket.getaddrinfo(host or None, port, type=socket.SOCK_STREAM,
                                                      flags=socket.AI_PASSIVE)[0]
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(addr)
    return sock


def make_server(host: str = "127.0.0.1", port: int = 8000, archive: str | Path | None = None,
                token: str | None = None, max_concurrent: int = 2, ray_cpus: int | None = None, demo: bool = False,
                *, manager=None, out: TextIO | None = None, log_level: str = "info"
                ) -> tuple[uvicorn.Server, socket.socket]:
    """The uvicorn server of :func:`serve` and its bound socket (``server.run(sockets=[sock])`` serves)."""
    root = Path(archive) if archive is not None else default_root()
    root.mkdir(parents=True, exist_ok=True)
    sock = bind(host, port)
    real_port = sock.getsockname()[1]
    out = out or sys.stdout

    def started(app) -> None:
        token_ = app.state.token
        print(f"aiea serve: archive {root.resolve()}, dashboard {dashboard_url(host, real_port, token_)}", file=out, flush=True)
        ray_conn = getattr(app.state.manager, "_connection", None)  # the default manager's (tests inject others)
        if ray_conn is not None:  # joined a cluster or private: a deployment must be able to tell
            print(f"aiea serve: Ray: {ray_conn.describe()}", file=out, flush=True)
        if demo:
            run_id = app.state.manager.launch(RunConfig(**DEMO_CONFIG))
            print(f"aiea serve: demo run {run_id}: {dashboard_url(host, real_port, token_, run_id)}", file=out,
                  flush=True)

    ray_options = {"local_cpus": ray_cpus} if ray_cpus else None
    app = create_app(root, manager=manager, token=token, max_concurrent=max_concurrent, ray_options=ray_options,
                     on_startup=started)
    # access_log off: event-stream URLs may carry ?token=. Open event streams would hold a graceful
    # shutdown for ever: they get a few seconds, then are cut (clients reconnect with Last-Event-ID).
    config = uvicorn.Config(app, log_level=log_level, access_log=False, lifespan="on", timeout_graceful_shutdown=3)
    return uvicorn.Server(config), sock


def serve(host: str = "127.0.0.1", port: int = 8000, archive: str | Path | None = None, token: str | None = None,
          max_concurrent: int = 2, ray_cpus: int | None = None, demo: bool = False) -> None:
    """Run the coordinator until interrupted (Ctrl-C): REST + SSE under /api, the dashboard at /."""
    server, sock = make_server(host, port, archive, token, max_concurrent, ray_cpus, demo)
    try:
        server.run(sockets=[sock])
    except KeyboardInterrupt:  # uvicorn re-raises the Ctrl-C it already handled (graceful shutdown done)
        pass
    finally:
        sock.close()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``aiea serve`` (and ``python -m api.serve``)."""
    parser.add_argument("--host", default="127.0.0.1", help="interface to bind (default 127.0.0.1: this machine only)")
    parser.add_argument("--port", type=int, default=8000, help="TCP port (0: any free one; the URL printed says which)")
    parser.add_argument("--archive", default=None, help="run archive folder (default $AIEA_ARCHIVE or ./aiea-runs)")
    parser.add_argument("--token", default=None, help="API token of POSTs (default $AIEA_API_TOKEN, else generated)")
    parser.add_argument("--max-concurrent", type=int, default=2, help="runs driven at once (the rest wait, pending)")
    parser.add_argument("--ray-cpus", type=int, default=None, help="CPUs of the private local Ray (default: all)")
    parser.add_argument("--demo", action="store_true", help="launch a short demo run (Walker-v0, 8 evaluations)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m api.serve", description="The aiea coordinator and dashboard.")
    add_arguments(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(name)s: %(message)s")
    logging.getLogger("api").setLevel(logging.INFO)
    serve(args.host, args.port, args.archive, args.token, args.max_concurrent, args.ray_cpus, args.demo)
    return 0


if __name__ == "__main__":
    sys.exit(main())
