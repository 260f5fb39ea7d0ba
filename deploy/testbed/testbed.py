"""A Ray cluster of separate network hosts on one Linux machine (needs root), for fault tests.

    sudo .venv/bin/python deploy/testbed/testbed.py up          # start it, print how to use it, Ctrl-C ends it
    sudo .venv/bin/python benchmarks/testbed_faults.py          # the fault scenarios (deploy/testbed/scenarios.py)

What it builds (every name starts with ``aiea-tb-<id>``; addresses only from 198.18.0.0/15,
the benchmarking range):

- a **LAN**: a network namespace holding a bridge; every host's link is a veth pair whose
  far end is a port of that bridge, so cutting a host's link (``ip link set PORT down``) is a
  cable pulled from the switch. The root namespace gets one port too (198.18.N.1): the REST
  client and ``ray job submit`` run there, like an operator's workstation.
- **hosts** (head, w1, w2, ...): each its own network namespace (own address, own loopback),
  mount namespace (own ``/tmp`` and ``/dev/shm``, so each has its own Ray session directory and
  object store) and UTS namespace (own hostname). On worker hosts the testbed folder, archive
  included, is hidden under an empty tmpfs: workers need no shared filesystem, and if they
  did, runs would fail here. The code is visible to every host (the venv is the "image").
- **Ray started as deploy/README.md tells an operator**: ``ray start --head`` on the head
  (Ray 2.60 turns on token authentication and writes the token to the head's ``~/.ray``; the
  testbed then copies it to each worker and to the client, as an operator would), and on
  each worker ``ray start --address=HEAD:6379`` under a restart loop (what systemd's
  ``Restart=always`` or a Kubernetes pod does: a raylet that Ray declared dead exits and must
  be started again to rejoin).
- the **coordinator** (``aiea serve``) on the head with the archive, joined to the cluster
  (``RAY_ADDRESS``), bound to the head's address.

Faults: :meth:`Testbed.cut` / :meth:`restore` (a host's link), :meth:`kill_host` (SIGKILL
every process in the host's network namespace, as pulling its power), :meth:`kill_coordinator`.
Everything made is removed on exit (atexit and SIGTERM/SIGINT handlers): the namespaces with
their links, the root-side link, every process started in a host, the testbed folder unless
``keep``.
"""

from __future__ import annotations

import atexit
import json
import os
import random
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PREFIX = "aiea-tb-"
VENV_BIN = Path(sys.executable).parent
GCS_PORT, DASH_PORT, API_PORT = 6379, 8265, 8000
API_TOKEN = "testbed-token"
# Ray --system-config for a cluster that notices a lost node in seconds, not minutes (deploy/README.md,
# "Testbed"): health checks every 2 s, a node dead after 5 missed ones (Ray 2.60: 3 s x 5, 10 s
# timeout each); gRPC keep-alive pings every 10 s (Ray: 300 s), so a connection into a partition
# fails in ~15 s instead of ~5 min and the calls on it are retried or fail over.
FAST_DETECTION = {"health_check_period_ms": 2000, "health_check_timeout_ms": 3000, "health_check_failure_threshold": 5,
                  "grpc_client_keepalive_time_ms": 10000, "grpc_client_keepalive_timeout_ms": 5000}


def have_privileges() -> str | None:
    """Why this machine cannot run the testbed (None: it can)."""
    if os.geteuid() != 0:
        return "the testbed needs root (network and mount namespaces)"
    for tool in ("ip", "unshare", "nsenter"):
        if shutil.which(tool) is None:
            return f"`{tool}` is not installed"
    if Path("/tmp") in VENV_BIN.resolve().parents:  # each host mounts its own /tmp over the root's
        return f"the Python environment ({VENV_BIN}) is under /tmp, which the testbed's hosts cannot see"
    probe = f"{PREFIX}probe-{os.getpid()}"
    r = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if r.returncode:
        return f"`ip netns add` failed: {r.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def sh(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run(list(args), capture_output=True, text=True)
    if check and r.returncode:
        raise RuntimeError(f"{' '.join(args)}: {r.stderr.strip() or r.stdout.strip()}")
    return r


def _free_subnet() -> int:
    """A third octet N so that 198.18.N.0/24 is not on any root-namespace interface."""
    used = sh("ip", "-o", "-4", "addr", "show").stdout
    for _ in range(200):
        n = random.randint(1, 254)
        if f"198.18.{n}." not in used:
            return n
    raise RuntimeError("no free 198.18.N.0/24 subnet")


@dataclass
class Host:
    name: str
    ip: str
    ns: str
    port: str  # its bridge port in the LAN namespace
    dir: Path  # its /tmp, seen from the root namespace
    worker: bool
    anchor: subprocess.Popen | None = None
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)


class Testbed:
    """Head + worker hosts; see the module docstring.

    :param workers: worker hosts started by :meth:`up`.
    :param head_cpus: the head's Ray CPUs (drivers' simulator pools live there; deploy/README.md
        says 1).
    :param worker_cpus: each worker's Ray CPUs (one PPO training per CPU).
    :param system_config: Ray ``--system-config`` for the head (the cluster's failure-detection
        timings; None: Ray's defaults).
    """

    def __init__(self, workers: int = 2, head_cpus: int = 1, worker_cpus: int = 1,
                 system_config: dict | None = None, deadline_factor: float | None = None, base: str | Path | None = None, keep: bool = False,
                 log=print):
        self.id = f"{os.getpid() % 100000:05d}"[-4:]
        self.tag = f"{PREFIX}{self.id}"
        self.n = _free_subnet()
        self.base = Path(base or f"/var/tmp/{self.tag}")
        self.archive = self.base / "archive"
        self.logs = self.base / "logs"
        self.lan = f"{self.tag}-lan"
        self.root_link = self.tag  # root-namespace side of the client's link (<= 15 chars)
        self.client_ip = f"198.18.{self.n}.1"
        self.head_ip = f"198.18.{self.n}.2"
        self.n_workers, self.head_cpus, self.worker_cpus = workers, head_cpus, worker_cpus
        self.system_config = system_config
        self.deadline_factor = deadline_factor  # the coordinator's AIEA_DEADLINE_FACTOR (None: its default)
        self.keep = keep
        self.log = log
        self.hosts: dict[str, Host] = {}
        self._next_ip = 11
        self._closed = False
        self._up = False

    # ------------------------------------------------------------------ network and hosts
    def _net(self) -> None:
        sh("ip", "netns", "add", self.lan)
        sh("ip", "-n", self.lan, "link", "add", "br0", "type", "bridge")
        sh("ip", "-n", self.lan, "link", "set", "br0", "up")
        sh("ip", "-n", self.lan, "link", "set", "lo", "up")
        sh("ip", "link", "add", self.root_link, "type", "veth", "peer", "name", "p-root", "netns", self.lan)
        sh("ip", "-n", self.lan, "link", "set", "p-root", "master", "br0", "up")
        sh("ip", "addr", "add", f"{self.client_ip}/24", "dev", self.root_link)
        sh("ip", "link", "set", self.root_link, "up")

    def add_host(self, name: str, worker: bool) -> Host:
        ip = self.head_ip if not worker else f"198.18.{self.n}.{self._next_ip}"
        if worker:
            self._next_ip += 1
        h = Host(name, ip, f"{self.tag}-{name}", f"p-{name}", self.base / "hosts" / name, worker)
        # A host restarted keeps its home (~/.ray/auth_token: the machine's disk) but gets a fresh
        # /tmp (its old Ray session is gone, as after a reboot).
        (h.dir / "tmp" / "home").mkdir(parents=True, exist_ok=True)
        for p in (h.dir / "tmp").iterdir():
            if p.name != "home":
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink()
        sh("ip", "-n", self.lan, "link", "del", h.port, check=False)  # a host restarted: its old cable
        sh("ip", "netns", "add", h.ns)
        self.hosts[name] = h  # from here on, close() removes it
        sh("ip", "link", "add", "eth0", "netns", h.ns, "type", "veth", "peer", "name", h.port, "netns", self.lan)
        sh("ip", "-n", self.lan, "link", "set", h.port, "master", "br0", "up")
        sh("ip", "-n", h.ns, "addr", "add", f"{ip}/24", "dev", "eth0")
        sh("ip", "-n", h.ns, "link", "set", "eth0", "up")
        sh("ip", "-n", h.ns, "link", "set", "lo", "up")
        # The host's own disk view: /tmp is its folder, /dev/shm its own; a worker also loses
        # sight of the whole testbed folder (the archive). A marker says the setup is done.
        (h.dir / "hosts").write_text(f"127.0.0.1 localhost\n{ip} {name}\n")  # its own name resolves
        setup = [f"hostname {name}", f"mount --bind {h.dir}/tmp /tmp", f"mount --bind {h.dir}/hosts /etc/hosts",
                 "mount -t tmpfs -o size=1g tmpfs /dev/shm"]
        if worker:
            setup.append(f"mount -t tmpfs -o size=1m,mode=0755 tmpfs {self.base}")
        setup += ["touch /tmp/.ready", "exec sleep 1000000000"]
        h.anchor = subprocess.Popen(["ip", "netns", "exec", h.ns, "unshare", "--mount", "--uts", "--propagation",
                                     "private", "--", "/bin/sh", "-c", " && ".join(setup)],
                                    start_new_session=True, stdout=subprocess.DEVNULL,
                                    stderr=open(self.logs / f"{name}-anchor.log", "ab"))
        _wait(lambda: (h.dir / "tmp" / ".ready").exists() or h.anchor.poll() is not None, 20, f"host {name} setup")
        if h.anchor.poll() is not None:
            raise RuntimeError(f"host {name} setup failed: {(self.logs / f'{name}-anchor.log').read_text()[-500:]}")
        return h

    def _env(self, h: Host, extra: dict | None = None) -> dict:
        env = {"PATH": f"{VENV_BIN}:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin",
               "HOME": "/tmp/home", "LANG": "C.UTF-8", "RAY_USAGE_STATS_ENABLED": "0",
               "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"}
        env.update(extra or {})
        return env

    def spawn(self, h: Host, what: str, argv: list[str], env: dict | None = None) -> subprocess.Popen:
        """Start ``argv`` inside host ``h`` (its network, mount and UTS namespaces)."""
        cmd = ["nsenter", "-t", str(h.anchor.pid), "-n", "-m", "-u", f"--wd={ROOT}", "--",
               "env", "-i", *[f"{k}={v}" for k, v in self._env(h, env).items()], *argv]
        out = open(self.logs / f"{h.name}-{what}.log", "ab")
        p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        h.procs[what] = p
        return p

    def run_in(self, h: Host, argv: list[str], env: dict | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
        cmd = ["nsenter", "-t", str(h.anchor.pid), "-n", "-m", "-u", f"--wd={ROOT}", "--",
               "env", "-i", *[f"{k}={v}" for k, v in self._env(h, env).items()], *argv]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)

    # ------------------------------------------------------------------ Ray and the coordinator
    def start_head(self) -> None:
        h = self.add_host("head", worker=False)
        argv = ["ray", "start", "--head", f"--node-ip-address={h.ip}", f"--port={GCS_PORT}",
                f"--num-cpus={self.head_cpus}", "--include-dashboard=true", "--dashboard-host=0.0.0.0",
                f"--dashboard-port={DASH_PORT}", "--object-store-memory=200000000", "--disable-usage-stats",
                "--block"]
        if self.system_config:
            argv.insert(3, f"--system-config={json.dumps(self.system_config, separators=(',', ':'))}")
        # Ray 2.60's way to token auth: a token in the head's ~/.ray (`ray get-auth-token --generate`);
        # `ray start --head` then turns authentication on by itself (RAY_AUTH_MODE left unset).
        r = self.run_in(h, ["ray", "get-auth-token", "--generate"], timeout=120)
        if r.returncode:
            raise RuntimeError(f"ray get-auth-token --generate: {r.stderr[-300:]}")
        self.spawn(h, "ray", argv)
        token = h.dir / "tmp" / "home" / ".ray" / "auth_token"
        _wait(lambda: token.exists() and token.stat().st_size > 0, 90, "the head's auth token")
        self.token_file = self.base / "client" / "auth_token"  # the operator's copy
        self.token_file.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(token, self.token_file)
        _wait(lambda: self._dashboard_up(), 120, "the head's dashboard")

    def _dashboard_up(self) -> bool:
        try:
            urllib.request.urlopen(f"{self.dashboard}/api/version", timeout=2)
            return True
        except urllib.error.HTTPError:  # 401 without the token: it is up
            return True
        except Exception:
            return False

    @property
    def dashboard(self) -> str:
        return f"http://{self.head_ip}:{DASH_PORT}"

    @property
    def api(self) -> str:
        return f"http://{self.head_ip}:{API_PORT}/api"

    def add_worker(self, name: str | None = None) -> Host:
        name = name or f"w{self._next_ip - 10}"  # w1 = .11, w2 = .12, ...: a new host never reuses a name
        h = self.add_host(name, worker=True)
        (h.dir / "tmp" / "home" / ".ray").mkdir(parents=True, exist_ok=True)
        shutil.copy(self.token_file, h.dir / "tmp" / "home" / ".ray" / "auth_token")  # the operator copies the token
        start = (f"ray start --address={self.head_ip}:{GCS_PORT} --node-ip-address={h.ip} "
                 f"--num-cpus={self.worker_cpus} --object-store-memory=200000000 --disable-usage-stats --block")
        loop = f'while :; do {start}; echo "testbed: ray start exited $?, restarting"; sleep 1; done'
        self.spawn(h, "ray", ["/bin/sh", "-c", loop], env={"RAY_AUTH_MODE": "token"})
        return h

    def start_coordinator(self) -> subprocess.Popen:
        h = self.hosts["head"]
        return self.spawn(h, "serve", ["aiea", "serve", "--host", h.ip, "--port", str(API_PORT), "--archive",
                                       str(self.archive), "--max-concurrent", "2"],
                          env={"RAY_ADDRESS": f"{h.ip}:{GCS_PORT}", "RAY_AUTH_MODE": "token",
                               "AIEA_API_TOKEN": API_TOKEN,
                               **({} if self.deadline_factor is None else {"AIEA_DEADLINE_FACTOR": str(self.deadline_factor)})})

    def wait_coordinator(self, timeout: float = 120) -> None:
        _wait(lambda: self.get("/runs") is not None, timeout, "the coordinator's REST API")

    def up(self) -> Testbed:
        atexit.register(self.close)
        self._old_handlers = {}
        if threading.current_thread() is threading.main_thread():  # SIGTERM/Ctrl-C: clean up, then exit
            for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
                self._old_handlers[sig] = signal.signal(sig, _raise_exit)
        self.base.mkdir(parents=True, exist_ok=True)
        self.logs.mkdir(exist_ok=True)
        self.archive.mkdir(exist_ok=True)
        self._net()
        self._up = True
        t0 = time.monotonic()
        self.start_head()
        for _ in range(self.n_workers):
            self.add_worker()
        self.start_coordinator()
        self.wait_nodes(1 + self.n_workers, 180)
        self.wait_coordinator()
        self.log(f"testbed {self.tag}: head {self.head_ip}, workers "
                 f"{', '.join(h.ip for h in self.hosts.values() if h.worker)}; up in {time.monotonic() - t0:.0f} s")
        return self

    # ------------------------------------------------------------------ looking at it
    def client_env(self) -> dict:
        """Environment of a client in the root namespace (REST, ``ray job submit``, state API)."""
        env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
        env.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(self.token_file), RAY_USAGE_STATS_ENABLED="0",
                   PATH=f"{VENV_BIN}:{env.get('PATH', '')}")
        return env

    def nodes(self) -> list[dict]:
        """Ray's node table (state API through the dashboard, from the root namespace)."""
        r = subprocess.run([str(VENV_BIN / "ray"), "list", "nodes", "--address", self.dashboard, "--format", "json",
                            "--limit", "100"], env=self.client_env(), capture_output=True, text=True, timeout=60)
        if r.returncode:
            return []
        try:
            return json.loads(r.stdout)
        except ValueError:
            return []

    def alive_ips(self) -> set[str]:
        return {n.get("node_ip") for n in self.nodes() if n.get("state") == "ALIVE"}

    def wait_nodes(self, count: int, timeout: float) -> float:
        t0 = time.monotonic()
        _wait(lambda: len(self.alive_ips()) >= count, timeout, f"{count} alive Ray nodes", every=2)
        return time.monotonic() - t0

    def tasks(self, name: str = "train_ppo") -> list[dict]:
        r = subprocess.run([str(VENV_BIN / "ray"), "list", "tasks", "--address", self.dashboard, "--format", "json",
                            "--detail", "--limit", "10000", "--filter", f"name={name}"],
                           env=self.client_env(), capture_output=True, text=True, timeout=90)
        try:
            return json.loads(r.stdout) if r.returncode == 0 else []
        except ValueError:
            return []

    def training_pids(self, host: str) -> list[int]:
        """PPO trainings running now on ``host`` (processes in its network namespace)."""
        out = []
        for pid in self.pids(host):
            try:
                if b"ray::train_ppo" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    out.append(pid)
            except OSError:
                pass
        return out

    def pids(self, host: str) -> list[int]:
        r = sh("ip", "netns", "pids", self.hosts[host].ns, check=False)
        return [int(x) for x in r.stdout.split()]

    def sees_archive(self, host: str) -> bool:
        r = self.run_in(self.hosts[host], ["/bin/sh", "-c", f"test -e {shlex.quote(str(self.archive))}"])
        return r.returncode == 0

    # ------------------------------------------------------------------ REST client (root namespace)
    def get(self, path: str, timeout: float = 5):
        try:
            with urllib.request.urlopen(self.api + path, timeout=timeout) as r:
                return json.loads(r.read())
        except Exception:
            return None

    def post(self, path: str, body: dict | None = None, timeout: float = 30) -> dict:
        req = urllib.request.Request(self.api + path, data=json.dumps(body or {}).encode(), method="POST",
                                     headers={"Authorization": f"Bearer {API_TOKEN}",
                                              "Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return json.loads(r.read())

    def launch(self, config: dict) -> str:
        return self.post("/runs", config)["run_id"]

    def job_submit(self, run_id: str, flags: list[str], wait: bool = False) -> subprocess.CompletedProcess:
        """``ray job submit`` from the root namespace: the run's driver is a Ray job on the head."""
        cmd = [str(VENV_BIN / "ray"), "job", "submit", "--address", self.dashboard, "--submission-id",
               f"{run_id}-{int(time.time())}"]
        if not wait:
            cmd.append("--no-wait")
        cmd += ["--", "python", "-m", "workers.job", "run", *flags, "--run-id", run_id, "--archive", str(self.archive)]
        return subprocess.run(cmd, env=self.client_env(), cwd=ROOT, capture_output=True, text=True, timeout=600)

    # ------------------------------------------------------------------ faults
    def cut(self, host: str) -> None:
        sh("ip", "-n", self.lan, "link", "set", self.hosts[host].port, "down")

    def restore(self, host: str) -> None:
        sh("ip", "-n", self.lan, "link", "set", self.hosts[host].port, "up")

    def kill_host(self, host: str) -> int:
        """SIGKILL every process of the host (its network namespace), then remove the host."""
        h = self.hosts.pop(host)
        n = _kill_ns(h.ns)
        for p in [h.anchor, *h.procs.values()]:
            p.poll()
        sh("ip", "-n", self.lan, "link", "del", h.port, check=False)  # both ends of its veth go
        sh("ip", "netns", "del", h.ns, check=False)
        return n

    def kill_coordinator(self) -> None:
        p = self.hosts["head"].procs["serve"]
        for pid in [*_children(p.pid), p.pid]:
            _signal(pid, signal.SIGKILL)
        p.wait(10)

    def restart_head(self) -> None:
        """The head host again (same address), as an operator or a pod restart brings it back."""
        self.start_head()
        self.start_coordinator()

    # ------------------------------------------------------------------ cleanup
    def close(self) -> None:
        if self._closed or not self._up:
            return
        self._closed = True
        for name in list(self.hosts):
            h = self.hosts.pop(name)
            _kill_ns(h.ns)
            sh("ip", "netns", "del", h.ns, check=False)
        sh("ip", "link", "del", self.root_link, check=False)
        sh("ip", "netns", "del", self.lan, check=False)
        if not self.keep:
            shutil.rmtree(self.base, ignore_errors=True)
        for sig, old in getattr(self, "_old_handlers", {}).items():
            signal.signal(sig, old)

    def __enter__(self) -> Testbed:
        return self.up()

    def __exit__(self, *exc) -> None:
        self.close()


def _raise_exit(signum, frame):
    raise SystemExit(128 + signum)


def _kill_ns(ns: str) -> int:
    """SIGKILL every process in network namespace ``ns`` (repeatedly: a dying supervisor may fork)."""
    killed = 0
    for _ in range(10):
        r = sh("ip", "netns", "pids", ns, check=False)
        pids = [int(x) for x in r.stdout.split()]
        if not pids:
            break
        for pid in pids:
            killed += _signal(pid, signal.SIGKILL)
        time.sleep(0.3)
    return killed


def _signal(pid: int, sig: int) -> int:
    try:
        os.kill(pid, sig)
        return 1
    except ProcessLookupError:
        return 0


def _children(pid: int) -> list[int]:
    out, todo = [], [pid]
    table = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                table[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    while todo:
        cur = todo.pop()
        for p, pp in table.items():
            if pp == cur:
                out.append(p)
                todo.append(p)
    return out


def _wait(pred, timeout: float, what: str, every: float = 0.25) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(every)
    raise TimeoutError(f"testbed: no {what} after {timeout:.0f} s")


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="a Ray head + worker hosts in network namespaces (root)")
    ap.add_argument("command", choices=["up", "check"])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    why = have_privileges()
    if why:
        print(f"testbed: error: {why}", file=sys.stderr)
        return 2
    if args.command == "check":
        print("testbed: this machine can run the testbed")
        return 0
    with Testbed(workers=args.workers) as tb:
        print(f"REST:       {tb.api}  (token {API_TOKEN})\ndashboard:  {tb.dashboard}\n"
              f"client env: RAY_AUTH_MODE=token RAY_AUTH_TOKEN_PATH={tb.token_file}\n"
              f"archive:    {tb.archive}\nlogs:       {tb.logs}\nCtrl-C stops and removes it all.", flush=True)
        while True:
            time.sleep(3600)


if __name__ == "__main__":
    sys.exit(main())
