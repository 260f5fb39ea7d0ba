"""deploy/ runs the coordinator: the manifests are valid Kubernetes / KubeRay objects, and the
coordinator's container (command, env, ports, probes), the image's default command and health
check, and the `ray up` head commands agree with `aiea serve`'s real parser and the real app."""

import io
import os
import re
import shlex
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
KUBERAY = ROOT / "deploy" / "kuberay"
K8S_VERSION = "1.29.0"  # the oldest Kubernetes these manifests are meant for

# Field names of KubeRay's ray.io/v1 API (RayClusterSpec, HeadGroupSpec, WorkerGroupSpec, RayJobSpec):
# no package ships KubeRay's CRD schema, so a misspelt field is caught here instead.
RAYCLUSTER_SPEC = {"ttlSecondsAfterIdle", "upgradeStrategy", "authOptions", "suspend", "managedBy",
                   "autoscalerOptions", "headServiceAnnotations", "enableInTreeAutoscaling",
                   "gcsFaultToleranceOptions", "headGroupSpec", "rayVersion", "workerGroupSpecs"}
HEAD_GROUP = {"template", "headService", "enableIngress", "resources", "labels", "rayStartParams", "serviceType"}
WORKER_GROUP = {"suspend", "groupName", "replicas", "minReplicas", "maxReplicas", "idleTimeoutSeconds", "resources",
                "labels", "rayStartParams", "template", "scaleStrategy", "numOfHosts"}
RAYJOB_SPEC = {"activeDeadlineSeconds", "backoffLimit", "rayClusterSpec", "submitterPodTemplate", "metadata",
               "clusterSelector", "submitterConfig", "managedBy", "deletionStrategy",
               "submitterFinishedTimeoutSeconds", "runtimeEnvYAML", "jobId", "submissionMode", "entrypointResources",
               "entrypoint", "entrypointNumCpus", "entrypointNumGpus", "ttlSecondsAfterFinished",
               "shutdownAfterJobFinishes", "suspend"}
SUBMISSION_MODES = {"K8sJobMode", "HTTPMode", "InteractiveMode", "SidecarMode"}


def load(name: str) -> dict:
    return yaml.safe_load((KUBERAY / name).read_text())


@pytest.fixture(scope="module")
def cluster() -> dict:
    return load("raycluster.yaml")


@pytest.fixture(scope="module")
def head_pod(cluster) -> dict:
    return cluster["spec"]["headGroupSpec"]["template"]["spec"]


@pytest.fixture(scope="module")
def coordinator(head_pod) -> dict:
    (c,) = [c for c in head_pod["containers"] if c["name"] == "aiea-coordinator"]
    return c


@pytest.fixture(scope="module")
def service() -> dict:
    return load("coordinator-service.yaml")


@pytest.fixture(scope="module")
def ingress() -> dict:
    return load("coordinator-ingress.yaml")


def serve_parser():
    """The real parser of `aiea serve` (the subcommand of aiea_service.cli)."""
    from aiea_service.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sub.choices["serve"]


def parse_serve(argv: list[str]):
    """``aiea serve ARGS`` as the CLI would parse it (SystemExit on an unknown or bad flag)."""
    from aiea_service.cli import build_parser

    assert argv[:2] == ["aiea", "serve"], argv
    return build_parser().parse_args(argv[1:])


def env_of(container: dict) -> dict:
    return {e["name"]: e for e in container.get("env", [])}


def expand(value: str, env: dict[str, str]) -> str:
    """Kubernetes' $(VAR) expansion of an env value from earlier variables."""
    return re.sub(r"\$\(([A-Za-z_][A-Za-z0-9_]*)\)", lambda m: env.get(m.group(1), m.group(0)), value)


def allowed_hosts(coordinator: dict, namespace: str = "team-a") -> list[str]:
    env = {"POD_NAMESPACE": namespace}
    return [h.strip() for h in expand(env_of(coordinator)["AIEA_ALLOWED_HOSTS"]["value"], env).split(",")]


def get_routes() -> set[str]:
    from api.main import create_app
    from api.settings import Settings

    app = create_app(Settings(archive=ROOT / "no-archive-needed"), manager=object())
    return {path for path, ops in app.openapi()["paths"].items() if "get" in ops}


class _Manager:
    """Stands in for the Ray run manager in the app's lifespan: the probes need no Ray."""

    def subscribe(self, fn):
        pass

    def resume_orphans(self):
        return []

    def active(self):
        return []


def serve_app(coordinator: dict, tmp_path: Path, monkeypatch):
    """The app `aiea serve` builds (api.serve.make_server), configured as the container is: its command's
    settings, AIEA_ALLOWED_HOSTS from the manifest (on a free loopback port, with a fresh archive)."""
    from api.serve import make_server
    from api.settings import from_args

    hosts = allowed_hosts(coordinator)
    monkeypatch.setenv("AIEA_ALLOWED_HOSTS", ",".join(hosts))
    settings = from_args(parse_serve(coordinator["command"]))
    assert settings.allowed_hosts == tuple(hosts)
    settings = settings.model_copy(update={"host": "127.0.0.1", "port": 0, "archive": tmp_path / "archive",
                                           "token": "t"})
    server, sock = make_server(settings, manager=_Manager(), out=io.StringIO())
    sock.close()
    return server.config.app


# --------------------------------------------------------------------------- Kubernetes schemas

def _validate(doc: dict) -> None:
    from kubernetes_validate import utils

    utils.validate(doc, K8S_VERSION, strict=True)  # strict: unknown fields are errors


def _pod_template(template: dict) -> dict:
    """A PodTemplateSpec of a KubeRay object as a v1 PodTemplate, so the core schema checks it."""
    return {"apiVersion": "v1", "kind": "PodTemplate", "metadata": {"name": "check"}, "template": template}


@pytest.mark.parametrize("name", ["archive-pvc.yaml", "coordinator-service.yaml", "coordinator-ingress.yaml"])
def test_core_objects_validate_against_kubernetes_schema(name):
    _validate(load(name))


def test_kuberay_pod_templates_validate_against_kubernetes_schema(cluster):
    job = load("rayjob.yaml")
    templates = [cluster["spec"]["headGroupSpec"]["template"],
                 *[g["template"] for g in cluster["spec"]["workerGroupSpecs"]], job["spec"]["submitterPodTemplate"]]
    for t in templates:
        _validate(_pod_template(t))


def test_schema_check_catches_a_bad_pod_field(cluster):
    from kubernetes_validate.utils import ValidationError

    bad = yaml.safe_load(yaml.safe_dump(cluster["spec"]["headGroupSpec"]["template"]))
    bad["spec"]["containers"][1]["readinessProbe"]["httpGet"]["paht"] = "/api/health"
    with pytest.raises(ValidationError):
        _validate(_pod_template(bad))


def test_kuberay_fields(cluster):
    job = load("rayjob.yaml")
    spec = cluster["spec"]
    assert set(spec) <= RAYCLUSTER_SPEC, set(spec) - RAYCLUSTER_SPEC
    assert set(spec["headGroupSpec"]) <= HEAD_GROUP
    for g in spec["workerGroupSpecs"]:
        assert set(g) <= WORKER_GROUP, set(g) - WORKER_GROUP
        assert g["minReplicas"] <= g["replicas"] <= g["maxReplicas"]
    for params in [spec["headGroupSpec"]["rayStartParams"], *[g["rayStartParams"] for g in spec["workerGroupSpecs"]]]:
        assert all(isinstance(v, str) for v in params.values()), params  # map[string]string in the CRD
    assert set(job["spec"]) <= RAYJOB_SPEC, set(job["spec"]) - RAYJOB_SPEC
    assert job["spec"]["submissionMode"] in SUBMISSION_MODES
    # KubeRay treats the first container as the Ray container (it adds ray start, its probes, its env)
    assert spec["headGroupSpec"]["template"]["spec"]["containers"][0]["name"] == "ray-head"


# --------------------------------------------------------------------------- the head pod

def test_head_pod_shares_what_a_ray_driver_needs(head_pod):
    """The coordinator is a Ray driver of the head's raylet: it must see its processes (Ray finds
    the local raylet by listing processes), its session directory and its object store."""
    assert head_pod["shareProcessNamespace"] is True
    by_name = {c["name"]: {m["mountPath"]: m["name"] for m in c["volumeMounts"]} for c in head_pod["containers"]}
    head, coord = by_name["ray-head"], by_name["aiea-coordinator"]
    for path in ("/tmp/ray", "/dev/shm", "/data"):
        assert head[path] == coord[path], path
    volumes = {v["name"]: v for v in head_pod["volumes"]}
    assert "emptyDir" in volumes[head["/tmp/ray"]]
    assert volumes[head["/dev/shm"]]["emptyDir"]["medium"] == "Memory"
    assert volumes[head["/data"]]["persistentVolumeClaim"]["claimName"] == load("archive-pvc.yaml")["metadata"]["name"]


def test_coordinator_command_is_aiea_serve(coordinator, head_pod):
    args = parse_serve(coordinator["command"])
    assert args.command == "serve" and args.fn.__name__ == "cmd_serve"
    assert args.host == "0.0.0.0"  # reachable through the Service (the pod IP)
    ports = {p["name"]: p["containerPort"] for p in coordinator["ports"]}
    assert args.port == ports["http"]
    mounts = {m["mountPath"] for m in coordinator["volumeMounts"]}
    assert any(args.archive.startswith(m + "/") for m in mounts), args.archive  # on the archive volume
    # the same folder the Ray jobs write (rayjob.yaml)
    entry = load("rayjob.yaml")["spec"]["entrypoint"].split()
    assert entry[entry.index("--archive") + 1] == args.archive
    # `aiea` is the project's console script
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["aiea"] == "aiea_service.cli:main"


def test_coordinator_joins_the_head_and_never_a_private_ray(coordinator, cluster):
    from workers.cluster import LOCAL, resolve_address

    value = env_of(coordinator)["RAY_ADDRESS"]["value"]
    address = resolve_address({"RAY_ADDRESS": value})
    assert address != LOCAL and address == value
    host, port = address.rsplit(":", 1)
    assert host in ("127.0.0.1", "localhost")  # the GCS of its own pod
    head = cluster["spec"]["headGroupSpec"]
    gcs = {p["name"]: p["containerPort"] for p in head["template"]["spec"]["containers"][0]["ports"]}["gcs"]
    assert int(port) == gcs == int(head["rayStartParams"].get("port", "6379"))


def test_api_token_comes_from_a_secret(coordinator, monkeypatch):
    from api.settings import TOKEN_ENV, from_args

    token = env_of(coordinator)[TOKEN_ENV]
    assert "value" not in token and token["valueFrom"]["secretKeyRef"]["name"]
    monkeypatch.setenv(TOKEN_ENV, "from-the-secret")
    assert from_args(parse_serve(coordinator["command"])).token == "from-the-secret"  # `aiea serve` without --token
    readme = (ROOT / "deploy" / "README.md").read_text()
    ref = token["valueFrom"]["secretKeyRef"]
    assert f"kubectl create secret generic {ref['name']} --from-literal={ref['key']}=" in readme


def test_probes_hit_the_health_route_with_an_accepted_host(coordinator, monkeypatch, tmp_path):
    """All three probes GET a real route of the app; sent as the kubelet sends them (the probe's
    Host header), the real `aiea serve` app answers 200."""
    from fastapi.testclient import TestClient

    routes = get_routes()
    ports = {p["name"]: p["containerPort"] for p in coordinator["ports"]}
    probes = [coordinator[k] for k in ("startupProbe", "readinessProbe", "livenessProbe")]
    for p in probes:
        assert p["httpGet"]["path"] == "/api/health" and p["httpGet"]["path"] in routes
        assert ports[p["httpGet"]["port"]] == ports["http"]

    with TestClient(serve_app(coordinator, tmp_path, monkeypatch), base_url="http://localhost") as client:
        for p in probes:
            headers = {h["name"]: h["value"] for h in p["httpGet"].get("httpHeaders", [])}
            r = client.get(p["httpGet"]["path"], headers=headers)
            assert r.status_code == 200, (headers, r.text)
            assert r.json()["status"] == "ok"
        for host in allowed_hosts(coordinator):  # through the Service or the Ingress
            assert client.get("/api/health", headers={"Host": host}).status_code == 200, host


def test_resources_requested_and_limited(head_pod, cluster):
    containers = list(head_pod["containers"])
    for g in cluster["spec"]["workerGroupSpecs"]:
        containers += g["template"]["spec"]["containers"]
    def cpu(q: str) -> float:
        return float(q[:-1]) / 1000 if q.endswith("m") else float(q)

    def mem(q: str) -> float:
        units = {"Ki": 2**10, "Mi": 2**20, "Gi": 2**30}
        return float(q[:-2]) * units[q[-2:]] if q[-2:] in units else float(q)

    for c in containers:
        res = c["resources"]
        assert {"cpu", "memory"} <= set(res["requests"]) and {"cpu", "memory"} <= set(res["limits"]), c["name"]
        assert cpu(res["requests"]["cpu"]) <= cpu(res["limits"]["cpu"])
        assert mem(res["requests"]["memory"]) <= mem(res["limits"]["memory"])


# --------------------------------------------------------------------------- Service, Ingress, allowed hosts

def test_service_selects_the_head_pod_and_its_http_port(service, cluster, coordinator):
    assert service["spec"]["selector"] == {"ray.io/cluster": cluster["metadata"]["name"], "ray.io/node-type": "head"}
    (port,) = service["spec"]["ports"]
    assert port["targetPort"] in {p["name"] for p in coordinator["ports"]}
    assert port["port"] == parse_serve(coordinator["command"]).port


def test_ingress_routes_to_the_service_over_tls(ingress, service):
    spec = ingress["spec"]
    hosts = [r["host"] for r in spec["rules"]]
    assert hosts and all(h in t["hosts"] for h in hosts for t in spec["tls"]) and all(t["secretName"] for t in spec["tls"])
    for rule in spec["rules"]:
        for path in rule["http"]["paths"]:
            backend = path["backend"]["service"]
            assert backend["name"] == service["metadata"]["name"]
            assert backend["port"]["name"] in {p["name"] for p in service["spec"]["ports"]}


def test_allowed_hosts_are_the_service_and_ingress_names(coordinator, service, ingress):
    hosts = allowed_hosts(coordinator, "team-a")
    name = service["metadata"]["name"]
    for h in (name, f"{name}.team-a", f"{name}.team-a.svc", f"{name}.team-a.svc.cluster.local"):
        assert h in hosts
    assert {r["host"] for r in ingress["spec"]["rules"]} <= set(hosts)
    env = list(env_of(coordinator))
    assert env.index("POD_NAMESPACE") < env.index("AIEA_ALLOWED_HOSTS")  # $(VAR) needs the earlier definition


def test_allowed_hosts_setting_exists_in_aiea_serve(coordinator, monkeypatch, tmp_path):
    """The trusted-host setting (`aiea serve --allowed-host`, `AIEA_ALLOWED_HOSTS`): a Host the
    manifest does not name is refused. The setting comes with the coordinator's hardening."""
    parser = serve_parser()
    if "--allowed-host" not in parser._option_string_actions:
        pytest.fail("`aiea serve --allowed-host` / AIEA_ALLOWED_HOSTS is missing: the manifests rely on it")
    from fastapi.testclient import TestClient

    with TestClient(serve_app(coordinator, tmp_path, monkeypatch), base_url="http://localhost") as client:
        # /api/health answers any Host (probes send the pod IP or localhost); other routes check it
        assert client.get("/api/tasks", headers={"Host": "aiea-coordinator"}).status_code == 200
        assert client.get("/api/tasks", headers={"Host": "evil.example"}).status_code == 400
        assert client.get("/api/health", headers={"Host": "evil.example"}).status_code == 200


# --------------------------------------------------------------------------- the image

def dockerfile_instruction(name: str) -> str:
    text = (ROOT / "deploy" / "Dockerfile").read_text().replace("\\\n", " ")
    (line,) = [ln for ln in text.splitlines() if ln.startswith(name + " ")]
    return line[len(name) + 1:].strip()


def test_image_default_command_is_the_coordinator():
    import json

    cmd = json.loads(dockerfile_instruction("CMD"))
    args = parse_serve(cmd)
    assert args.host == "0.0.0.0" and args.archive.startswith("/data/")
    assert dockerfile_instruction("EXPOSE") == str(args.port)
    health = dockerfile_instruction("HEALTHCHECK")
    url = re.search(r"http://127\.0\.0\.1:(\d+)(/\S*)", health)
    assert url and int(url.group(1)) == args.port and url.group(2) in get_routes()
    assert "wget" in health and "wget" in dockerfile_instruction("RUN apt-get update")


# --------------------------------------------------------------------------- `ray up`

@pytest.fixture(scope="module")
def ray_up() -> dict:
    return yaml.safe_load((ROOT / "deploy" / "ray-up" / "cluster.yaml").read_text())


def test_ray_up_commands_are_valid_shell(ray_up):
    for key in ("head_start_ray_commands", "worker_start_ray_commands", "initialization_commands"):
        for cmd in ray_up[key]:
            r = subprocess.run(["bash", "-n", "-c", cmd], capture_output=True, text=True)
            assert r.returncode == 0, (cmd, r.stderr)
            inner = re.search(r"sh -c '([^']*)'", cmd)
            if inner:
                r = subprocess.run(["sh", "-n", "-c", inner.group(1)], capture_output=True, text=True)
                assert r.returncode == 0, (inner.group(1), r.stderr)


def test_ray_up_starts_aiea_serve_after_ray_on_the_head(ray_up):
    cmds = ray_up["head_start_ray_commands"]
    i_ray = next(i for i, c in enumerate(cmds) if "ray start --head" in c)
    i_serve = next(i for i, c in enumerate(cmds) if "aiea serve" in c)
    assert i_ray < i_serve
    serve = cmds[i_serve]
    argv = shlex.split(re.search(r"(aiea serve[^&;']*)", serve).group(1))
    args = parse_serve(argv)
    assert args.host == "127.0.0.1"  # reached through an SSH tunnel only
    gcs = re.search(r"--port=(\d+)", cmds[i_ray]).group(1)
    assert f"RAY_ADDRESS=127.0.0.1:{gcs}" in serve
    mounts = [o.split()[1].split(":")[1] for o in ray_up["docker"]["run_options"] if o.startswith("-v ")]
    assert any(args.archive.startswith(m + "/") for m in mounts)  # the head's disk, bind-mounted
    assert "--token" not in argv and "AIEA_API_TOKEN" in serve  # the token comes from the environment
    assert any("--env-file" in o for o in ray_up["docker"]["head_run_options"])
    readme = (ROOT / "deploy" / "README.md").read_text()
    assert f"-L {args.port}:127.0.0.1:{args.port}" in readme  # the SSH tunnel to the dashboard


# --------------------------------------------------------------------------- an unreachable cluster

def test_joining_an_unreachable_cluster_says_so_quickly():
    """RAY_ADDRESS naming a dead address: a clear error within the connect timeout, no private Ray
    (Ray itself would retry for ever, and `aiea serve` sat in its startup without a word)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again below: nobody listens there
    code = ("from workers.cluster import connect, ClusterUnreachableError\n"
            "try:\n    connect()\nexcept ClusterUnreachableError as e:\n    print('UNREACHABLE', e)\n")
    env = {"RAY_ADDRESS": f"127.0.0.1:{port}", "AIEA_RAY_CONNECT_TIMEOUT": "2", "RAY_USAGE_STATS_ENABLED": "0",
           "PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp")}
    t0 = time.monotonic()
    try:
        r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("connect() to a dead RAY_ADDRESS did not return within 60 s")
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"UNREACHABLE cannot reach the Ray cluster at 127.0.0.1:{port} (RAY_ADDRESS)" in r.stdout
    assert time.monotonic() - t0 < 45


def test_wait_for_gcs_returns_once_something_listens():
    from workers.cluster import ClusterUnreachableError, wait_for_gcs

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        wait_for_gcs(f"127.0.0.1:{s.getsockname()[1]}", timeout_s=2)
        port = s.getsockname()[1]
    with pytest.raises(ClusterUnreachableError, match="within 0.5 s"):
        wait_for_gcs(f"127.0.0.1:{port}", timeout_s=0.5)
    wait_for_gcs("auto", timeout_s=0.1)  # not host:port: Ray resolves it


def test_aiea_run_against_an_unreachable_cluster_is_one_error_line(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {"RAY_ADDRESS": f"127.0.0.1:{port}", "AIEA_RAY_CONNECT_TIMEOUT": "1", "RAY_USAGE_STATS_ENABLED": "0",
           "PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp")}
    r = subprocess.run([sys.executable, "-m", "aiea_service", "run", "--task", "Walker-v0", "--pop-size", "2",
                        "--max-evals", "2", "--ppo-updates", "1", "--archive", str(tmp_path / "runs")],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr[-2000:]
    lines = r.stderr.strip().splitlines()
    assert lines[-1].startswith(f"aiea: error: cannot reach the Ray cluster at 127.0.0.1:{port}"), r.stderr[-2000:]
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("own_handler", [True, False])
def test_joining_keeps_the_sigterm_handler_of_the_process(monkeypatch, own_handler):
    """ray.init installs a SIGTERM handler that raises SystemExit anywhere; the coordinator's own
    (uvicorn's graceful shutdown: what a Kubernetes container stop sends) must survive joining.
    ray.init is replaced by a stand-in that does just that to the handler (the real one is in
    deploy/e2e_local.py --signal TERM)."""
    import signal

    import ray

    from workers import cluster

    def ray_init(**kwargs):  # what Ray's init does to the handler
        signal.signal(signal.SIGTERM, lambda *a: None)

    def mine(signum, frame):
        pass

    original = signal.getsignal(signal.SIGTERM)
    with socket.socket() as gcs:
        gcs.bind(("127.0.0.1", 0))
        gcs.listen()
        monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{gcs.getsockname()[1]}")
        monkeypatch.setattr(ray, "is_initialized", lambda: False)
        monkeypatch.setattr(ray, "init", ray_init)
        try:
            signal.signal(signal.SIGTERM, mine if own_handler else signal.SIG_DFL)
            conn = cluster.connect(connect_timeout_s=2)
            after = signal.getsignal(signal.SIGTERM)
        finally:
            signal.signal(signal.SIGTERM, original)
    assert not conn.private and conn.started
    if own_handler:
        assert after is mine
    else:
        assert callable(after) and after is not mine  # nothing of ours to keep: Ray's stays
