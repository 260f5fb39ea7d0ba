"""The KubeRay head pod on one machine: a Ray head, a second raylet, and the coordinator joined to them.

    .venv/bin/python deploy/e2e_local.py [--signal KILL|TERM] [--no-unreachable] [--json FILE] [--keep]

What it does, mirroring deploy/kuberay/raycluster.yaml:

1. ``ray start --head`` (0 logical CPUs, so that nothing but the driver can run there) and a
   second raylet (``ray start --address``, 2 CPUs: the PPO worker), each in its own process
   group, with a temporary directory and free ports so it cannot clash with any other Ray on
   the machine, and Ray's token authentication on (``RAY_AUTH_MODE=token``, the token in
   ``RAY_AUTH_TOKEN``, as a Kubernetes Secret would give it).
2. The coordinator started with the command and environment of the manifest's
   ``aiea-coordinator`` container (read from the YAML; only the port, the archive folder, the
   namespace and the GCS port are substituted, and it binds 127.0.0.1 here): it must say it
   joined the cluster (not a private Ray), and answer ``/api/health`` with a loopback Host as
   the probes send it.
3. A tiny run launched over REST; once some of its trainings are stored the coordinator is
   SIGKILLed (a container crash; ``--signal TERM``: stopped as the kubelet stops a container) and
   started again: the run resumes on the same cluster and
   completes with eval ids 0..N-1 exactly once, every training on the second raylet (node ids in
   the archive against the raylets' own ``--node_id``).
4. A coordinator whose ``RAY_ADDRESS`` points at nothing: what it says and how long it takes.

Stops only what it started, by process group (never ``ray stop``). Prints one JSON document;
exit status 0 when every check of 1-3 holds.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import yaml

from workers.procs import descendants

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "deploy" / "kuberay" / "raycluster.yaml"
BIN = Path(sys.executable).parent  # the venv's aiea and ray
RUN = dict(task="Walker-v0", algorithm="aiea", seed=0, pop_size=4, max_evals=6, ppo_updates=2, ppo_steps=16,
           eval_every=1)
NAMESPACE = "default"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def coordinator_container() -> dict:
    cluster = yaml.safe_load(MANIFEST.read_text())
    containers = cluster["spec"]["headGroupSpec"]["template"]["spec"]["containers"]
    return next(c for c in containers if c["name"] == "aiea-coordinator")


def flag(cmd: list[str], name: str, value: str) -> list[str]:
    out = list(cmd)
    out[out.index(name) + 1] = value
    return out


def manifest_command(port: int, archive: Path, gcs_port: int, token: str) -> tuple[list[str], dict, dict]:
    """The container's command and env, made runnable here; also the manifest's env as written."""
    c = coordinator_container()
    cmd = flag(flag(flag(c["command"], "--port", str(port)), "--archive", str(archive)), "--host", "127.0.0.1")
    cmd[0] = str(BIN / cmd[0])
    written = {}
    env = {}
    for e in c["env"]:
        if "value" in e:
            written[e["name"]] = e["value"]
            env[e["name"]] = re.sub(r"\$\(([A-Z_]+)\)", lambda m: env.get(m.group(1), ""), e["value"])
        elif "fieldRef" in e.get("valueFrom", {}):
            env[e["name"]] = NAMESPACE
        elif "secretKeyRef" in e.get("valueFrom", {}):
            env[e["name"]] = token
    env["RAY_ADDRESS"] = env["RAY_ADDRESS"].rsplit(":", 1)[0] + f":{gcs_port}"
    return cmd, env, written


def raylet_node_id(group_leader: int, deadline_s: float = 90) -> str | None:
    """The ``--node_id`` of the raylet started under ``group_leader`` (a ``ray start --block``)."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        for _, cmd in descendants(group_leader):
            m = re.search(r"raylet .*--node_id=([0-9a-f]+)", cmd)
            if m:
                return m.group(1)
        time.sleep(0.5)
    return None


def start_node(make_args, log: Path, env: dict, procs: list, tries: int = 3) -> subprocess.Popen:
    """``ray start ... --block`` in its own process group, until it says it started. A loaded
    machine can miss Ray's fixed 30 s node start-up deadline: then try again (fresh ports)."""
    for _ in range(tries):
        offset = log.stat().st_size if log.exists() else 0
        proc = subprocess.Popen(ray_cmd(*make_args()), cwd=log.parent, env=env, stdout=log.open("ab"),
                                stderr=subprocess.STDOUT, start_new_session=True)
        procs.append(proc)
        end = time.monotonic() + 180
        while time.monotonic() < end and proc.poll() is None:
            if "Ray runtime started" in log.read_bytes()[offset:].decode(errors="replace"):
                return proc
            time.sleep(0.5)
        stop_group(proc)
        procs.remove(proc)
    raise RuntimeError(f"ray start failed {tries} times: {log.read_text(errors='replace')[-2000:]}")


def stop_group(proc: subprocess.Popen, grace_s: float = 30) -> None:
    """SIGTERM the process group we started, then SIGKILL whatever of its tree is left (by pid)."""
    tree = [proc.pid, *(p for p, _ in descendants(proc.pid))]
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    end = time.monotonic() + grace_s
    while time.monotonic() < end and any(Path(f"/proc/{p}").exists() for p in tree):
        proc.poll()
        time.sleep(0.25)
    for p in tree:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        pass


def http(method: str, url: str, body: dict | None = None, headers: dict | None = None,
         timeout: float = 10) -> tuple[int, dict | str]:
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": "application/json",
                                                                         **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            text = r.read().decode()
            status = r.status
    except urllib.error.HTTPError as exc:
        text, status = exc.read().decode(errors="replace"), exc.code
    try:
        return status, json.loads(text)
    except ValueError:
        return status, text


class Coordinator:
    def __init__(self, cmd: list[str], env: dict, log: Path, port: int):
        self.log, self.port = log, port
        self.offset = log.stat().st_size if log.exists() else 0
        self.t0 = time.monotonic()
        self.proc = subprocess.Popen(cmd, cwd=log.parent, env=env, stdout=log.open("ab"), stderr=subprocess.STDOUT,
                                     start_new_session=True)

    def output(self) -> str:
        return self.log.read_bytes()[self.offset:].decode(errors="replace")

    def wait_healthy(self, timeout: float = 180) -> float:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"coordinator exited ({self.proc.returncode}): {self.output()[-3000:]}")
            try:  # the probes' request: GET /api/health with a loopback Host
                status, _ = http("GET", f"http://127.0.0.1:{self.port}/api/health", headers={"Host": "localhost"},
                                 timeout=3)
                if status == 200:
                    return round(time.monotonic() - self.t0, 1)
            except OSError:
                pass
            time.sleep(0.5)
        raise RuntimeError("coordinator not healthy in time: " + self.output()[-3000:])

    def stop(self, sig: int = signal.SIGKILL) -> int:
        """Signal the coordinator alone (KILL: a crashed container; TERM: the kubelet stopping it)."""
        self.proc.send_signal(sig)
        try:
            return self.proc.wait(60)
        except subprocess.TimeoutExpired:  # the kubelet too sends KILL after the grace period
            self.proc.kill()
            return self.proc.wait(30)


def wait_run(port: int, run_id: str, pred, timeout: float) -> dict:
    end, run = time.monotonic() + timeout, None
    while time.monotonic() < end:
        try:
            status, run = http("GET", f"http://127.0.0.1:{port}/api/runs/{run_id}")
            if status == 200 and pred(run):
                return run
        except OSError:
            pass
        time.sleep(0.5)
    raise RuntimeError(f"timed out waiting on run {run_id}; last: {json.dumps(run)[:800]}")


def ray_cmd(*args: str) -> list[str]:
    return [str(BIN / "ray"), "start", *args, "--disable-usage-stats", "--block"]


def serve_has_allowed_host() -> bool:
    from aiea_service.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return "--allowed-host" in sub.choices["serve"]._option_string_actions


def wait_ray_line(c, timeout_s: float) -> str | None:
    """The coordinator's line saying which Ray it uses (printed or logged once it has joined)."""
    end = time.monotonic() + timeout_s
    while True:
        line = next((ln for ln in c.output().splitlines() if "Ray: " in ln and "Ray: connecting" not in ln), None)
        if line or time.monotonic() > end:
            return line
        time.sleep(1)


def unreachable_check(tmp: Path, env: dict, cmd: list[str]) -> dict:
    """The coordinator pointed at a GCS nobody listens on: what does it do, and how fast?"""
    port = free_port()
    cmd = flag(flag(cmd, "--port", str(port)), "--archive", str(tmp / "archive"))
    env = dict(env, RAY_ADDRESS=f"127.0.0.1:{free_port()}", AIEA_RAY_CONNECT_TIMEOUT="10")
    log = tmp / "unreachable.log"
    c = Coordinator(cmd, env, log, port)
    out: dict = {"ray_address": env["RAY_ADDRESS"]}
    end = time.monotonic() + 150
    health = None
    while time.monotonic() < end and c.proc.poll() is None:
        try:
            health, _ = http("GET", f"http://127.0.0.1:{port}/api/health", headers={"Host": "localhost"}, timeout=3)
            if health == 200:
                break
        except OSError:
            pass
        time.sleep(1)
    out["seconds"] = round(time.monotonic() - c.t0, 1)
    out["exited"] = c.proc.poll() is not None
    out["exit_code"] = c.proc.returncode
    out["serves_reads"] = health == 200
    if health == 200:
        s, runs = http("GET", f"http://127.0.0.1:{port}/api/runs")
        out["runs_listed"] = s == 200 and isinstance(runs, dict) and len(runs.get("runs", [])) >= 1
    if c.proc.poll() is None:
        stop_group(c.proc)
    text = c.output()
    out["output_lines"] = [ln for ln in text.splitlines() if "aiea" in ln.lower() or "error" in ln.lower()][-6:]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, help="also write the result here")
    ap.add_argument("--keep", action="store_true", help="keep the temporary folder (logs, archive)")
    ap.add_argument("--no-unreachable", action="store_true", help="skip check 4")
    ap.add_argument("--signal", choices=["KILL", "TERM"], default="KILL", help="how the coordinator is stopped")
    args = ap.parse_args(argv)

    t_start = time.monotonic()
    tmp = Path(tempfile.mkdtemp(prefix="aiea-e2e-"))
    ray_token = secrets.token_hex(16)
    api_token = secrets.token_hex(16)
    base = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    base.update(RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=ray_token,
                PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    out: dict = {"tmp": str(tmp), "run_config": RUN}
    procs: list[subprocess.Popen] = []
    coordinators: list[Coordinator] = []
    try:
        # -- 1. the cluster: head (1 CPU) + a second raylet (2 CPUs) ------------------------------
        gcs = 0

        def head_args() -> list[str]:
            nonlocal gcs
            gcs = free_port()
            p = {k: free_port() for k in ("client", "agent", "agent_grpc", "metrics", "runtime_env", "dashboard")}
            return ["--head", f"--port={gcs}", "--num-cpus=0", f"--temp-dir={tmp / 'ray'}",
                    "--include-dashboard=false", f"--dashboard-port={p['dashboard']}",
                    f"--ray-client-server-port={p['client']}", f"--dashboard-agent-listen-port={p['agent']}",
                    f"--dashboard-agent-grpc-port={p['agent_grpc']}", f"--metrics-export-port={p['metrics']}",
                    f"--runtime-env-agent-port={p['runtime_env']}"]

        def worker_args() -> list[str]:
            p = {k: free_port() for k in ("agent", "agent_grpc", "metrics", "runtime_env")}
            return [f"--address=127.0.0.1:{gcs}", "--num-cpus=2", f"--temp-dir={tmp / 'ray'}",
                    f"--dashboard-agent-listen-port={p['agent']}", f"--dashboard-agent-grpc-port={p['agent_grpc']}",
                    f"--metrics-export-port={p['metrics']}", f"--runtime-env-agent-port={p['runtime_env']}"]

        head = start_node(head_args, tmp / "head.log", base, procs)
        head_id = raylet_node_id(head.pid)
        worker = start_node(worker_args, tmp / "worker.log", base, procs)
        worker_id = raylet_node_id(worker.pid)
        out["cluster"] = {"gcs": f"127.0.0.1:{gcs}", "head_node_id": head_id, "worker_node_id": worker_id,
                          "start_s": round(time.monotonic() - t_start, 1)}
        if not (head_id and worker_id):
            raise RuntimeError("no raylet node ids")

        # -- 2. the coordinator, as the manifest runs it ----------------------------------------
        port = free_port()
        archive = tmp / "archive"
        cmd, env_vars, written = manifest_command(port, archive, gcs, api_token)
        env = dict(base, **env_vars)
        out["coordinator"] = {"command": cmd[1:], "env": sorted(env_vars), "manifest_ray_address": written["RAY_ADDRESS"]}
        c1 = Coordinator(cmd, env, tmp / "coordinator.log", port)
        coordinators.append(c1)
        out["coordinator"]["first_start_healthy_s"] = c1.wait_healthy()
        ray_line = wait_ray_line(c1, 90)  # the coordinator joins from a thread of its own: serving reads first
        out["coordinator"]["first_start_ray_line"] = ray_line
        joined = bool(ray_line) and f"joined the Ray cluster at {env['RAY_ADDRESS']} (2 nodes" in ray_line
        out["coordinator"]["joined_not_private"] = joined
        auth = {"Authorization": f"Bearer {api_token}"}
        if serve_has_allowed_host():  # the trusted-host setting: the Service name passes, others do not
            # /api/health answers any Host (the probes'); every other route checks it
            ok_host, _ = http("GET", f"http://127.0.0.1:{port}/api/tasks", headers={"Host": "aiea-coordinator"})
            bad_host, _ = http("GET", f"http://127.0.0.1:{port}/api/tasks", headers={"Host": "evil.example"})
            out["allowed_hosts"] = {"aiea-coordinator": ok_host, "evil.example": bad_host}
        else:
            out["allowed_hosts"] = "not checked: `aiea serve` has no --allowed-host in this tree"

        # -- 3. a run over REST, the coordinator killed mid-run and restarted ---------------------
        t_run = time.monotonic()
        status, created = http("POST", f"http://127.0.0.1:{port}/api/runs", RUN, auth, timeout=30)
        if status != 201:
            raise RuntimeError(f"POST /api/runs: {status} {created}")
        run_id = created["run_id"]
        wait_run(port, run_id, lambda r: r["evals_used"] >= 2, 300)
        t_sig = time.monotonic()
        code = c1.stop(getattr(signal, f"SIG{args.signal}"))
        out["kill"] = {"signal": f"SIG{args.signal}", "after_s": round(t_sig - t_run, 1), "exit_code": code,
                       "exit_s": round(time.monotonic() - t_sig, 1),
                       "traceback_in_output": "Traceback" in c1.output()}
        from aiea_service.archive import RunReader

        time.sleep(1)
        before = RunReader(run_id, archive)
        stored = sorted(before.eval_ids())
        out["kill"].update(status_on_disk=before.manifest().status, stored_eval_ids=stored)

        c2 = Coordinator(cmd, env, tmp / "coordinator.log", port)
        coordinators.append(c2)
        out["restart"] = {"healthy_s": c2.wait_healthy()}
        run = wait_run(port, run_id, lambda r: r["status"] in ("completed", "failed", "cancelled"), 400)
        out["restart"]["ray_line"] = wait_ray_line(c2, 90)
        said2 = c2.output()
        out["restart"]["joined_same_cluster"] = f"joined the Ray cluster at {env['RAY_ADDRESS']}" in said2
        out["restart"]["cluster_nodes_unchanged"] = (raylet_node_id(head.pid, 5), raylet_node_id(worker.pid, 5)) == (
            head_id, worker_id)
        reader = RunReader(run_id, archive)
        rows = [r for r in reader.table().to_pylist() if r["kind"] == "real"]
        ids = sorted(r["eval_id"] for r in rows)
        nodes = {r["node_id"] for r in rows}
        m = reader.manifest()
        out["run"] = {"run_id": run_id, "status": run["status"], "evals_used": run["evals_used"],
                      "real_eval_ids": ids, "row_status": sorted({r["status"] for r in rows}),
                      "node_ids": sorted(nodes), "attempts": m.attempts,
                      "history": [h["status"] for h in m.history], "check": reader.check(),
                      "seconds": round(time.monotonic() - t_run, 1)}
        n = RUN["max_evals"]
        out["ok"] = bool(joined and out["restart"]["joined_same_cluster"]
                         and out["restart"]["cluster_nodes_unchanged"]
                         and out["kill"]["status_on_disk"] == "running" and 0 < len(stored) < n
                         and run["status"] == "completed" and ids == list(range(n))
                         and nodes == {worker_id} and m.attempts == 2 and reader.check() == []
                         and (args.signal == "KILL" or not out["kill"]["traceback_in_output"])
                         and (not isinstance(out["allowed_hosts"], dict)
                              or out["allowed_hosts"] == {"aiea-coordinator": 200, "evil.example": 400}))
        for c in coordinators:
            if c.proc.poll() is None:
                stop_group(c.proc)
        # -- 4. an unreachable cluster --------------------------------------------------------
        if not args.no_unreachable:
            out["unreachable"] = unreachable_check(tmp, env, cmd)
    except Exception as exc:
        out["ok"] = False
        out["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        for c in coordinators:
            if c.proc.poll() is None:
                stop_group(c.proc)
        for p in reversed(procs):
            stop_group(p)
        out["total_s"] = round(time.monotonic() - t_start, 1)
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    text = json.dumps(out, indent=2, default=str)
    print(text)
    if args.json:
        Path(args.json).write_text(text)
    return 0 if out.get("ok") else 1


if __name__ == "__main__":
    sys.exit(main())
