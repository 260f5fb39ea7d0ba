"""``aiea serve`` and ``python -m api.serve``: the coordinator and its dashboard on uvicorn.

Both take the same flags, those of :class:`api.settings.Settings` (each also an ``AIEA_*`` variable).

Binds 127.0.0.1 by default (the API can launch CPU-hours of work: exposing it is a decision to
make explicitly with ``host``: it warns that reads are then open to the network and traffic is
plain HTTP). The socket is bound before uvicorn starts, so the printed URL carries the real port
even with ``port=0``; a busy port is one ``aiea: error:`` line. The URL carries the token in its
fragment (``/#?token=``), which a browser never sends (no Referer, no proxy log); the dashboard
keeps it in localStorage and sends it as the Bearer header of its POSTs.
"""

from __future__ import annotations

import argparse
import errno
import logging
import os
import socket
import sys
from pathlib import Path
from typing import TextIO

import uvicorn

from aiea_service.config import RunConfig

from .connections import connection_cap, guarded_protocol, raise_descriptor_limit
from .main import create_app
from .settings import Settings, SettingsError, add_arguments, from_args

# audit generation 1: the demo shows the surrogate's Kendall tau too (4 more trainings off budget)
DEMO_CONFIG = dict(task="Walker-v0", algorithm="aiea", pop_size=4, max_evals=8, ppo_updates=10, audit=(1,))


WILDCARDS = ("", "0.0.0.0", "::")
SWITCH_INTERVAL_S = 0.001


class ServeError(Exception):
    """A start-up problem worth one line (``aiea: error: ...``), not a traceback."""


def dashboard_url(host: str, port: int, token: str | None, run_id: str | None = None) -> str:
    """The page to open: ``http://HOST:PORT/#?token=...`` (``#/runs/<id>?token=...`` for one run): the
    token sits in the fragment, which browsers never send to a server. ``token`` None: the page without it
    (a token the operator supplied is never printed)."""
    shown = {"": "127.0.0.1", "0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host)
    if ":" in shown:
        shown = f"[{shown}]"
    path = f"/runs/{run_id}" if run_id else ""
    if token is None:
        return f"http://{shown}:{port}/" + (f"#{path}" if path else "")
    return f"http://{shown}:{port}/#{path}?token={token}"


def bind(host: str, port: int) -> socket.socket:
    """A listening-ready socket on ``host:port``; ServeError (one line) if the port is taken or the host unknown."""
    try:
        family, kind, proto, _, addr = socket.getaddrinfo(host or None, port, type=socket.SOCK_STREAM,
                                                          flags=socket.AI_PASSIVE)[0]
    except socket.gaierror as exc:
        raise ServeError(f"cannot bind --host {host!r}: {exc.strerror}") from None
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(addr)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise ServeError(f"port {port} on {host or '*'} is already in use (another `aiea serve`?); "
                             "pick another with --port N (--port 0: any free one)") from None
        raise ServeError(f"cannot bind {host}:{port}: {exc.strerror}") from None
    return sock


def configure_logging(level: int = logging.INFO) -> None:
    """Show this project's INFO lines (resumed runs, Ray steps) on stderr, once; others' at WARNING."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s", "%H:%M:%S"))
    handler.set_name("aiea-serve")
    for name in ("api", "workers", "aiea_service"):
        log = logging.getLogger(name)
        log.setLevel(level)
        if not any(h.get_name() == "aiea-serve" for h in log.handlers):
            log.addHandler(handler)
        log.propagate = False  # one line each, whatever the root logger does


def startup_notes(host: str, port: int, root: Path, token: str, token_generated: bool) -> list[str]:
    """What ``aiea serve`` prints at start (the address, the token, warnings)."""
    shown = token if token_generated else None  # a token from AIEA_API_TOKEN or --token-file is never printed
    lines = [f"aiea serve: archive {root.resolve()}", f"aiea serve: listening on http://"
             f"{'[' + host + ']' if ':' in host else host or '0.0.0.0'}:{port}",
             f"aiea serve: dashboard {dashboard_url(host, port, shown)}"]
    if not token_generated:
        lines.append("aiea serve: API token: the one you set (AIEA_API_TOKEN or --token-file; not printed); the "
                     "dashboard keeps it once you open /#?token=<token>")
    if host in WILDCARDS:
        addrs = _host_addresses()
        if addrs:
            lines.append("aiea serve: reachable at " + ", ".join(f"http://{'[' + a + ']' if ':' in a else a}:{port}/"
                                                               for a in addrs))
    if host in WILDCARDS or not _is_loopback(host):
        lines.append(f"aiea serve: WARNING: bound to {host or 'all interfaces'}: every GET (runs, evaluations, "
                     "designs, reports) is open to anyone who can reach this port, and traffic is plain HTTP "
                     "(the token too); put a TLS proxy in front, and add --allowed-host NAME for each name clients "
                     "use")
    if token_generated:
        lines.append(f"aiea serve: token generated for this start; for curl:  export AIEA_API_TOKEN={token}")
        lines.append("aiea serve: (a Ray warning about 'token authentication' concerns Ray's own cluster auth, "
                     "not this token)")
    return lines


def _host_addresses() -> list[str]:
    """This machine's non-loopback addresses (what a wildcard bind is reachable at)."""
    try:
        infos = socket.getaddrinfo(socket.gethostname(), None, type=socket.SOCK_STREAM)
    except OSError:
        return []
    return sorted({i[4][0] for i in infos if not _is_loopback(i[4][0])})


def _is_loopback(host: str) -> bool:
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def run_lines(out: TextIO):
    """A manager listener printing one line per generation and per finished run (the terminal is not silent)."""
    def listener(run_id: str, event: dict) -> None:
        kind = event.get("event")
        if kind == "generation":
            best = event.get("best_reward")
            print(f"aiea serve: run {run_id}: generation {event.get('generation')}, {event.get('evals_used')}/"
                  f"{event.get('budget')} real evaluations, best {'-' if best is None else f'{best:.4f}'}",
                  file=out, flush=True)
        elif kind == "status" and event.get("status") in ("completed", "failed", "cancelled"):
            print(f"aiea serve: run {run_id} {event['status']}", file=out, flush=True)

    return listener


def make_server(settings: Settings, *, manager=None, out: TextIO | None = None,
                log_level: str = "info") -> tuple[uvicorn.Server, socket.socket]:
    """The uvicorn server of :func:`serve` and its bound socket (``server.run(sockets=[sock])`` serves)."""
    root = settings.archive
    root.mkdir(parents=True, exist_ok=True)
    host = settings.host
    sock = bind(host, settings.port)
    real_port = sock.getsockname()[1]
    out = out or sys.stdout
    generated = settings.token is None
    bound = sock.getsockname()[0]
    # the address clients use is allowed as a Host too, when it is a specific name
    names = (*settings.allowed_hosts, *((host,) if host not in WILDCARDS else ()))

    def started(app) -> None:
        token_ = app.state.token
        for line in startup_notes(host if host not in WILDCARDS else bound, real_port, root, token_, generated):
            print(line, file=out, flush=True)
        ray_conn = getattr(app.state.manager, "_connection", None)  # the default manager's (tests inject others)
        if ray_conn is not None and hasattr(ray_conn, "describe"):  # joined a cluster or private: say which
            print(f"aiea serve: Ray: {ray_conn.describe()}", file=out, flush=True)
        app.state.manager.subscribe(run_lines(out))
        if settings.demo:
            run_id = app.state.manager.launch(RunConfig(**DEMO_CONFIG))
            print(f"aiea serve: demo run {run_id}: "
                  f"{dashboard_url(host, real_port, token_ if generated else None, run_id)}", file=out, flush=True)
            print("aiea serve: (its first trainings load or compile the simulator's kernels in each Ray worker: "
                  "up to a minute or two on a machine's first start)", file=out, flush=True)

    app = create_app(settings.model_copy(update={"allowed_hosts": names}), manager=manager, on_startup=started)
    # access_log off by default (--access-log turns it on): event-stream URLs may carry ?token=. Open event
    # streams would hold a graceful shutdown for ever: they get a few seconds, then are cut (clients
    # reconnect with Last-Event-ID).
    # Connection floods (docs/hardening.md): a cap on open connections and a deadline for request heads.
    soft = raise_descriptor_limit()
    cap = connection_cap(settings.max_connections, soft)
    if cap < settings.max_connections:
        print(f"aiea serve: at most {cap} connections (open-file limit {soft}; raise it with ulimit -n to allow "
              f"--max-connections {settings.max_connections})", file=out, flush=True)
    config = uvicorn.Config(app, log_level=log_level, access_log=settings.access_log, lifespan="on",
                            timeout_graceful_shutdown=3, http=guarded_protocol(cap, settings.header_timeout_s),
                            backlog=min(2048, cap))
    return uvicorn.Server(config), sock


def serve(settings: Settings) -> None:
    """Run the coordinator until interrupted (Ctrl-C): REST + SSE under /api, the dashboard at /."""
    configure_logging()
    if settings.ray_address:  # where workers.cluster (and Ray itself) look for the cluster to join
        os.environ["RAY_ADDRESS"] = settings.ray_address
    server, sock = make_server(settings)
    print("aiea serve: starting: Ray (a private local instance unless RAY_ADDRESS is set; a minute or so on a "
          "machine's first start) and the run manager ...", file=sys.stdout, flush=True)
    # Hand the interpreter lock round every 1 ms (Python's default: 5 ms), so that the event loop (health,
    # streams) waits less behind worker threads busy with archive reads during a read flood.
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    try:
        server.run(sockets=[sock])
    except KeyboardInterrupt:  # uvicorn re-raises the Ctrl-C it already handled (graceful shutdown done)
        pass
    finally:
        sock.close()


def serve_from_args(args: argparse.Namespace) -> None:
    """:func:`serve` with the settings of a command line parsed with :func:`api.settings.add_arguments`."""
    try:
        settings = from_args(args)
    except SettingsError as exc:
        raise ServeError(str(exc)) from None
    serve(settings)


def build_parser() -> argparse.ArgumentParser:
    """``python -m api.serve``'s parser: the flags of ``aiea serve`` (api.settings.add_arguments)."""
    parser = argparse.ArgumentParser(prog="python -m api.serve", description="The aiea coordinator and dashboard.")
    add_arguments(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(name)s: %(message)s")
    try:
        serve_from_args(args)
    except ServeError as exc:
        print(f"aiea: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
