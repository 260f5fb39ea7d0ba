"""The connection policy: which Ray cluster a run uses.

=====================================  ==================================================
situation                              what :func:`connect` does
=====================================  ==================================================
Ray already initialised in this        use it as is (tests' session fixture, a script that
process                                called ``ray.init(address=cluster.address)``)
inside a Ray job (``ray job submit``)  the job's cluster (the job supervisor sets
                                       ``RAY_ADDRESS`` for the entrypoint)
``RAY_ADDRESS=host:6379`` set          that cluster; if nothing answers there within
                                       ``connect_timeout_s`` (``$AIEA_RAY_CONNECT_TIMEOUT``,
                                       default 60 s), :class:`ClusterUnreachableError` --
                                       never a private instance instead
no ``RAY_ADDRESS``                     a **private** local Ray (``address="local"``), shut
                                       down when the run ends; never attaches silently to
                                       another cluster running on the machine
=====================================  ==================================================

The private local instance declares the machine's cores (or ``num_cpus``) for PPO tasks plus
``headroom`` logical CPUs for the simulator pool, whose actors hold fractional CPUs for life but
only work while PPO does not (within one run the two phases alternate); without the headroom a
pool of 0.25-CPU actors would take a whole PPO slot away on a small machine.

Nothing here imports Ray at module level.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from aiea_service.errors import SetupError

LOCAL = "local"
LOOPBACK = "127.0.0.1"
JOB_ENV = "RAY_JOB_CONFIG_JSON_ENV_VAR"  # set by Ray's job supervisor for a job's entrypoint process
CONNECT_TIMEOUT_ENV = "AIEA_RAY_CONNECT_TIMEOUT"
CONNECT_TIMEOUT_S = 60.0  # a head started beside us (same pod) is up well within this

logger = logging.getLogger(__name__)


class ClusterUnreachableError(ConnectionError, SetupError):
    """``RAY_ADDRESS`` names a cluster that does not answer (Ray itself would retry for ever).
    A SetupError too: bad input from the environment, so ``aiea run`` says it in one line."""


def in_ray_job(environ=None) -> bool:
    """True inside the entrypoint process of a Ray job (``ray job submit``)."""
    env = os.environ if environ is None else environ
    return bool(env.get(JOB_ENV))


def job_submission_id(environ=None) -> str | None:
    env = os.environ if environ is None else environ
    try:
        meta = json.loads(env.get(JOB_ENV) or "{}").get("metadata") or {}
    except ValueError:
        return None
    return meta.get("job_submission_id")


def resolve_address(environ=None) -> str:
    """``"local"`` (start a private instance) or the address of the cluster to join."""
    env = os.environ if environ is None else environ
    addr = (env.get("RAY_ADDRESS") or "").strip()
    if addr.startswith(("http://", "https://")):
        raise ValueError(f"RAY_ADDRESS={addr} is a dashboard (job submission) address; a run joins a cluster by "
                         "its GCS address (RAY_ADDRESS=host:6379), or is submitted with `ray job submit`")
    if addr:
        return addr
    if in_ray_job(env):
        return "auto"  # the supervisor always sets RAY_ADDRESS; this is only a fallback
    return LOCAL


@dataclass
class RayConnection:
    address: str  # "local" for a private instance, else what we joined (or "existing")
    started: bool  # this object called ray.init (and close() calls ray.shutdown)
    private: bool  # a private local instance (its resources are exactly what we declared)

    def describe(self) -> str:
        """One line for people: which Ray this process uses, and how big it is."""
        import ray

        try:
            nodes = [n for n in ray.nodes() if n.get("Alive")]
            cpus = sum(n.get("Resources", {}).get("CPU", 0) for n in nodes)
            size = f"{len(nodes)} node{'s' if len(nodes) != 1 else ''}, {cpus:g} CPUs"
        except Exception as exc:  # only a description: never fail the caller
            size = f"size unknown: {type(exc).__name__}"
        if self.private:
            return f"a private local instance ({size}), shut down on exit"
        if self.address == "existing":
            return f"the Ray this process had already joined ({size})"
        return f"joined the Ray cluster at {self.address} ({size})"

    def close(self) -> None:
        if self.started:
            import ray

            if ray.is_initialized():
                ray.shutdown()
            self.started = False


def wait_for_gcs(address: str, timeout_s: float | None = None) -> None:
    """Return once ``host:port`` accepts a TCP connection; :class:`ClusterUnreachableError` after
    ``timeout_s`` (default ``$AIEA_RAY_CONNECT_TIMEOUT`` or 60 s). ``ray.init`` against a dead
    address retries for ever (5 min measured, still "Failed to connect to GCS" log lines), so
    this is what tells a coordinator's user, and its startup probe, that the address is wrong."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        return  # "auto" and the like: Ray resolves those itself
    if timeout_s is None:
        try:
            timeout_s = float(os.environ.get(CONNECT_TIMEOUT_ENV) or CONNECT_TIMEOUT_S)
        except ValueError:
            timeout_s = CONNECT_TIMEOUT_S
    host = host.strip("[]")
    hosts = [host]
    if host in ("127.0.0.1", "localhost", "::1"):  # Ray dials the node's own IP for these: accept either
        try:
            from ray._private.services import resolve_ip_for_localhost  # private, hence the guard

            hosts.append(resolve_ip_for_localhost(host))
        except Exception:
            pass
    end = time.monotonic() + timeout_s
    warned = False
    while True:
        for h in dict.fromkeys(hosts):
            try:
                with socket.create_connection((h, int(port)), timeout=min(5.0, max(0.5, timeout_s))):
                    return
            except OSError as e:
                exc = e
        if time.monotonic() >= end:
            raise ClusterUnreachableError(
                f"cannot reach the Ray cluster at {address} (RAY_ADDRESS) within {timeout_s:g} s: {exc}; "
                "start it, fix RAY_ADDRESS, or unset it for a private local Ray") from None
        if not warned:
            logger.warning("Ray cluster at %s not reachable yet (%s); waiting up to %g s", address, exc, timeout_s)
            warned = True
        time.sleep(1.0)


@contextlib.contextmanager
def keep_sigterm_handler() -> Iterator[None]:
    """``ray.init`` replaces the main thread's SIGTERM handler with one that raises SystemExit
    wherever the process is. A handler the process had installed itself (uvicorn's graceful
    shutdown in ``aiea serve``, which a Kubernetes container stop relies on) is put back; the
    default one (``aiea run``) is left to Ray's, which at least runs the clean-ups."""
    main = threading.current_thread() is threading.main_thread()
    before = signal.getsignal(signal.SIGTERM) if main else None
    try:
        yield
    finally:
        if main and callable(before) and signal.getsignal(signal.SIGTERM) is not before:
            signal.signal(signal.SIGTERM, before)


def connect(num_cpus: int | None = None, num_gpus: int | None = None, headroom: int = 1,
            include_dashboard: bool | None = None, runtime_env: dict | None = None,
            log_to_driver: bool | None = None, connect_timeout_s: float | None = None) -> RayConnection:
    """Connect this process to Ray according to the policy above.

    :param num_cpus: private instance only: CPUs for PPO tasks (default: the machine's cores).
    :param num_gpus: private instance only (default: Ray's detection).
    :param headroom: private instance only: extra logical CPUs that host the simulator pool.
    :param runtime_env: when joining a cluster from outside a job (e.g. ``{"py_modules": [...]}``
        if the cluster's image lacks this package); inside a job the job's own env applies.
    :param connect_timeout_s: joining only: how long the cluster's address may not answer.
    """
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if ray.is_initialized():
        return RayConnection("existing", started=False, private=False)
    address = resolve_address()
    if address == LOCAL:
        cpus = int(num_cpus) if num_cpus else (os.cpu_count() or 1)
        # ray.init maps _node_ip_address=127.0.0.1 to the host's address unless Ray thinks clusters are off
        # (its Windows/macOS mode); for a private instance that is exactly right: it listens on loopback only.
        from ray._private import ray_constants  # private: Ray has no public switch for this

        cluster_mode = ray_constants.ENABLE_RAY_CLUSTER
        ray_constants.ENABLE_RAY_CLUSTER = False
        try:
            _init_private(ray, cpus, headroom, num_gpus, include_dashboard, log_to_driver)
        finally:
            ray_constants.ENABLE_RAY_CLUSTER = cluster_mode
        return RayConnection(LOCAL, started=True, private=True)
    wait_for_gcs(address, connect_timeout_s)
    with keep_sigterm_handler():
        ray.init(address=address, runtime_env=runtime_env, logging_level=logging.WARNING,
                 log_to_driver=True if log_to_driver is None else log_to_driver)
    return RayConnection(address, started=True, private=False)


def free_port(host: str = LOOPBACK) -> int:
    """A TCP port nothing listens on now (the OS's choice)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


AGENT_PORTS = ("dashboard_agent_listen_port", "metrics_agent_port", "runtime_env_agent_port", "metrics_export_port")
ENV_PORTS = ("DASHBOARD_METRIC_PORT", "AUTOSCALER_METRIC_PORT")  # read by the head's own processes


@contextlib.contextmanager
def private_ports() -> Iterator[dict[str, int]]:
    """While ``ray.init(address="local")`` runs: every port its node would take from Ray's fixed defaults is a
    free one instead (yields them by name).

    ``ray.init`` has no argument for the dashboard agent's HTTP port, so a private instance bound Ray's
    default 52365, and a user's own ``ray start --head`` on the same machine then had no job agent
    (``ray job submit``: "No available agent to submit job"); two private instances clashed the same
    way. The node's parameters are built by ``ray._private.parameter.RayParams`` (private: Ray has no
    public switch), so that class is wrapped for the duration of the call."""
    try:
        from ray._private import parameter
    except ImportError:  # another Ray layout: start as Ray would
        yield {}
        return
    original = parameter.RayParams
    ports = {name: free_port() for name in AGENT_PORTS}
    # the head's dashboard and autoscaler-monitor processes read their metrics ports from the environment
    # (default 44227 and 44217): set for the processes ray.init starts, put back afterwards
    env = {name: str(free_port()) for name in ENV_PORTS}
    before = {name: os.environ.get(name) for name in env}
    os.environ.update(env)

    class PrivateRayParams(original):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs):
            for name, port in ports.items():
                if kwargs.get(name) in (None, 0):
                    kwargs[name] = port
            super().__init__(*args, **kwargs)
            if getattr(self, "dashboard_agent_listen_port", None) in (None, DEFAULT_AGENT_PORT):
                self.dashboard_agent_listen_port = ports["dashboard_agent_listen_port"]

    parameter.RayParams = PrivateRayParams
    try:
        yield {**ports, **{k: int(v) for k, v in env.items()}}
    finally:
        parameter.RayParams = original
        for name, value in before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


DEFAULT_AGENT_PORT = 52365  # ray_constants.DEFAULT_DASHBOARD_AGENT_LISTEN_PORT


def _init_private(ray, cpus: int, headroom: int, num_gpus, include_dashboard, log_to_driver) -> None:
    for attempt in (1, 2):  # a busy machine can miss Ray's node start-up deadline: try once more
        try:
            # _node_ip_address: the private instance's GCS, raylet and agents listen on loopback only;
            # private_ports: and on ports nobody else expects (never Ray's fixed defaults)
            with keep_sigterm_handler(), private_ports():  # ray.init replaces the process's SIGTERM handler
                ray.init(address=LOCAL, num_cpus=cpus + max(0, int(headroom)), num_gpus=num_gpus,
                         _node_ip_address=LOOPBACK,
                         include_dashboard=bool(include_dashboard), logging_level=logging.WARNING,
                         log_to_driver=bool(log_to_driver), configure_logging=True)
            break
        except Exception as exc:
            if attempt == 2 or "timed out during startup" not in str(exc):
                raise
            logging.getLogger(__name__).warning("local Ray did not start in time (%s); retrying once", exc)
            ray.shutdown()


# --------------------------------------------------------------------------- leftovers of a killed private instance
# A private instance's node processes die with the driver, but after a kill -9 of the driver Ray's
# dashboard and runtime-env agents can outlive it and keep their ports (before issue 30 the fixed 52365,
# which made the next private start fail; now free ports, but the processes still hold memory). The coordinator records its instance's session folder; the next start
# (and a clean shutdown) ends the processes still running from that session, and only those.

def private_session_dir() -> str | None:
    """The session folder of the private instance this process started (None if unknown)."""
    try:
        import ray._private.worker as w  # private: Ray has no public accessor for the node's session folder

        node = w._global_node
        return node.get_session_dir_path() if node is not None else None
    except Exception:  # noqa: BLE001
        return None


def _session_processes(session_dir: str) -> list[int]:
    """Pids of this user's processes of the session: a command line that names ``session_dir``, or an
    open file inside it. Ray's agents rename their process title (``ray::DashboardAgent``), which
    drops the session folder from their command line, but they keep their logs there open."""
    me, uid = os.getpid(), os.getuid()
    inside = session_dir.rstrip("/") + "/"
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == me:
            continue
        try:
            if d.stat().st_uid != uid:
                continue
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace")
        except OSError:
            continue
        if session_dir in cmd or _has_open_file_in(d, inside):
            out.append(int(d.name))
    return out


def _has_open_file_in(proc: Path, folder: str) -> bool:
    try:
        fds = list((proc / "fd").iterdir())
    except OSError:
        return False
    for fd in fds:
        try:
            if os.readlink(fd).startswith(folder):
                return True
        except OSError:
            continue
    return False


def reap_session(session_dir: str, grace_s: float = 5.0) -> list[int]:
    """End the processes left from a private instance's session (SIGTERM, then SIGKILL); their pids."""
    if not session_dir or "session_" not in Path(session_dir).name:
        return []  # only ever a Ray session folder, never a broad match
    pids = _session_processes(session_dir)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGTERM)
        except OSError:
            pass
    end = time.monotonic() + grace_s
    while time.monotonic() < end and any(Path(f"/proc/{p}").exists() and not _zombie(p) for p in pids):
        time.sleep(0.1)
    for pid in pids:
        if Path(f"/proc/{pid}").exists() and not _zombie(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
    return pids


def _zombie(pid: int) -> bool:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return text[text.rindex(")") + 2:].startswith("Z")


def reap_recorded(record: Path) -> list[int]:
    """End what is left of the session recorded in ``record`` (by a previous, killed coordinator)."""
    try:
        data = json.loads(Path(record).read_text())
        session, owner = data.get("session_dir"), data.get("pid")
    except (OSError, ValueError, AttributeError):
        return []
    if isinstance(owner, int) and owner != os.getpid() and Path(f"/proc/{owner}").exists() and not _zombie(owner):
        return []  # its coordinator is alive (another one on this archive): its Ray is not ours to end
    pids = reap_session(session) if isinstance(session, str) else []
    if pids:
        logging.getLogger(__name__).warning("ended %d process(es) left from the private Ray session %s of a "
                                            "previous coordinator: %s", len(pids), session, pids)
    try:
        Path(record).unlink()
    except OSError:
        pass
    return pids


def record_session(record: Path) -> None:
    session = private_session_dir()
    if session:
        tmp = Path(record).with_suffix(".tmp")
        tmp.parent.mkdir(parents=True, exist_ok=True)  # a study's archive may not exist yet
        tmp.write_text(json.dumps({"session_dir": session, "pid": os.getpid()}))
        os.replace(tmp, record)
