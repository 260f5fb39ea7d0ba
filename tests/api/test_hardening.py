"""The coordinator under abuse and carelessness (issue 13): bounded work, damaged runs isolated, a tighter surface.

Each test names the item it covers; all of them failed on the code before the fix.
"""

from __future__ import annotations

import json
import logging
import socket
import threading
import time
from pathlib import Path

import anyio
import pytest
from fastapi.testclient import TestClient

from aiea_service.archive import RunWriter
from aiea_service.config import RunConfig

from .conftest import AUTH, TINY, TOKEN, Factory, launch, wait_for


def completed(client, manager, **overrides) -> str:
    run_id = launch(client, **overrides)
    assert manager.wait(timeout=60)
    return run_id


def make_client(archive, manager, **kwargs) -> TestClient:
    from api import Settings, create_app

    return TestClient(create_app(Settings(archive=archive, token=TOKEN, poll_s=0.05, **kwargs), manager=manager))


# --------------------------------------------------------------------------- 1 frames

def test_frames_are_bounded_and_other_routes_stay_responsive(archive, manager):
    """Item 1: at most ``frame_jobs`` designs compute at once, up to ``frame_queue`` wait (no thread held),
    more distinct requests get 429 + Retry-After at once; requests for a design already computing share its
    job; /api/tasks answers meanwhile; results are cached."""
    from api.deps import get_frame_source

    release = threading.Event()
    running, calls = [0, 0], []  # now, most at once

    async def slow_frames(task, body, actions, every):
        calls.append(every)
        running[0] += 1
        running[1] = max(running[1], running[0])
        while not release.is_set():  # a Ray task that takes its time
            await anyio.sleep(0.01)
        running[0] -= 1
        return {"world": [], "frames": [{"step": 0, "robot_com": [0.0, 0.0], "polygons": []}]}

    results: list = []
    with make_client(archive, manager, frame_jobs=2, frame_queue=6) as client:
        client.app.dependency_overrides[get_frame_source] = lambda: slow_frames
        run_id = completed(client, manager)

        def get(every):
            results.append(client.get(f"/api/runs/{run_id}/designs/0/frames", params={"every": every}))

        everies = [1, 1, 1, *range(2, 20)]  # 19 distinct designs, one asked 3 times
        threads = [threading.Thread(target=get, args=(e,)) for e in everies]
        for t in threads:
            t.start()
        wait_for(lambda: len(results) >= 19 - 6, timeout=30)  # the refused ones answer at once
        t0 = time.monotonic()
        assert client.get("/api/tasks").status_code == 200
        assert time.monotonic() - t0 < 2.0
        release.set()
        for t in threads:
            t.join(30)
        codes = [r.status_code for r in results]
        assert set(codes) <= {200, 429} and codes.count(429) >= 19 - 6 and codes.count(200) >= 6, codes
        assert all(r.headers.get("Retry-After") for r in results if r.status_code == 429)
        assert running[1] <= 2 and len(calls) <= 6 and calls.count(1) <= 1, (running, calls)
        n = len(calls)
        assert client.get(f"/api/runs/{run_id}/designs/0/frames", params={"every": calls[0]}).status_code == 200
        assert len(calls) == n  # cached


def test_frame_cache_is_bounded_in_bytes():
    """Item 1: the cache holds at most its byte budget."""
    from api.frames import FrameCache

    cache = FrameCache(size=100, max_bytes=1000)
    for i in range(10):
        cache.put(("run", "t", i, 4), b"x" * 300)
    assert cache.bytes <= 1000 and len(cache) == 3 and cache.get(("run", "t", 9, 4)) is not None


# --------------------------------------------------------------------------- 2 limits, pending cap, lazy checkpoints

def test_run_limits_in_one_place_with_the_reason(client):
    """Item 2: bounds with a reason in the 422; the paper's largest settings pass."""
    for field, value in [("ppo_updates", 3 * 10**8), ("eval_every", 10**9), ("ppo_steps", 10**6),
                         ("max_evals", 10**9), ("seed", 2**40), ("pop_size", 10**6)]:
        r = client.post("/api/runs", json={**TINY, field: value}, headers=AUTH)
        assert r.status_code == 422, (field, r.text)
        msg = " ".join(e["msg"] for e in r.json()["detail"])
        assert "at most" in msg and "(" in msg, msg  # the bound and why
    RunConfig(task="Thrower-v0", pop_size=20, max_evals=200, ppo_updates=1000, eval_every=1000, seed=2**32 - 1)


def test_cli_refuses_a_huge_training_in_one_line(tmp_path, capsys):
    from aiea_service import cli

    assert cli.main(["run", "--task", "Walker-v0", "--ppo-updates", str(3 * 10**8), "--archive", str(tmp_path),
                     "--local"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("aiea: error:") and "ppo_updates is at most" in err[0]


def test_pending_runs_are_capped_and_have_no_threads(archive):
    """Item 2: 1 slot + 2 waiting, the 4th POST is 429 (no folder made); waiting runs own no thread."""
    from workers.manager import RunManager

    before = {t.name for t in threading.enumerate()}
    m = RunManager(archive, evaluator_factory=Factory(delay=0.2), max_concurrent=1, max_pending=2)
    try:
        with make_client(archive, m) as c:
            ids = [launch(c) for _ in range(3)]
            r = c.post("/api/runs", json=TINY, headers=AUTH)
            assert r.status_code == 429 and r.headers["Retry-After"], r.text
            assert len([d for d in archive.iterdir() if d.is_dir()]) == 3
            new = [t.name for t in threading.enumerate() if t.name not in before]
            assert sum(n.startswith("run-") and n != "run-queue-leases" for n in new) == 1, new
            assert sum(n.startswith("lease-heartbeat") for n in new) == 1, new
            assert c.post(f"/api/runs/{ids[2]}/cancel", headers=AUTH).status_code == 202  # queued: cancelled now
            assert c.get(f"/api/runs/{ids[2]}").json()["status"] == "cancelled"
    finally:
        m.close(cancel=True, timeout=30)


def test_train_body_builds_checkpoints_lazily(monkeypatch):
    """Item 2: a training of 10^7 updates evaluated every update does not materialise 10^7 checkpoints before
    its first update (the model is a stand-in whose first learn() stops the training: only the schedule counts)."""
    import tracemalloc

    from aiea_service.control import ppo

    class Stop(Exception):
        pass

    class FirstLearnStops:
        def learn(self, **kw):
            raise Stop

    monkeypatch.setattr(ppo, "build_model", lambda *a, **kw: (FirstLearnStops(), None))
    tracemalloc.start()
    try:
        with pytest.raises(Stop):
            ppo.train_body("Walker-v0", None, ppo.PPOSettings(updates=10**7, eval_every=1, n_steps=8))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 10 * 2**20, peak  # the list alone was ~800 MB


# --------------------------------------------------------------------------- 3 damaged runs

def _manifest(archive: Path, run_id: str) -> Path:
    return archive / run_id / "manifest.json"


def test_damaged_runs_are_listed_and_isolated(client, manager, archive):
    """Item 3: wrong types, garbage and a truncated batch file: the list answers (damaged + reason), routes
    answer JSON naming the file without machine paths, the stream sends `error`, other runs are untouched."""
    good = completed(client, manager)
    typed = completed(client, manager)
    garbage = completed(client, manager)
    trunc = completed(client, manager)
    data = json.loads(_manifest(archive, typed).read_text())
    _manifest(archive, typed).write_text(json.dumps({**data, "config": "x", "created_at": 5}))
    _manifest(archive, garbage).write_text("{not json")
    batch = sorted((archive / trunc / "evaluations").glob("*.parquet"))[0]
    batch.write_bytes(batch.read_bytes()[:40])

    r = client.get("/api/runs")
    assert r.status_code == 200, r.text
    runs = {x["run_id"]: x for x in r.json()["runs"]}
    assert runs[good]["status"] == "completed"
    for rid, what in [(typed, "manifest.json"), (garbage, "manifest.json"), (trunc, batch.name)]:
        assert runs[rid]["status"] == "damaged" and what in runs[rid]["error"], runs[rid]
    assert str(archive) not in r.text and "/tmp" not in r.text
    assert {x["run_id"] for x in client.get("/api/runs", params={"status": "damaged"}).json()["runs"]} == \
        {typed, garbage, trunc}
    assert client.get(f"/api/runs/{typed}").json()["status"] == "damaged"
    for rid, what in [(typed, "manifest.json"), (trunc, batch.name)]:
        for path in ("evaluations", "best", "generations", "archive.parquet"):
            e = client.get(f"/api/runs/{rid}/{path}")
            assert e.status_code >= 400 and e.headers["content-type"].startswith("application/json"), (path, e.text)
            assert what in e.json()["detail"] and "/tmp" not in e.text, e.text
        with client.stream("GET", f"/api/runs/{rid}/events") as s:
            text = "".join(s.iter_text())
        assert "event: error" in text and what in text and "retry:" in text
    assert client.get(f"/api/runs/{good}/evaluations").status_code == 200


def test_cli_runs_and_resume_name_a_damaged_run_in_one_line(tmp_path, capsys):
    from aiea_service import cli

    w = RunWriter.create("broken", RunConfig(**TINY).model_dump(), root=tmp_path)
    w.close()
    data = json.loads(_manifest(tmp_path, "broken").read_text())
    _manifest(tmp_path, "broken").write_text(json.dumps({**data, "config": "x"}))
    assert cli.main(["runs", "--archive", str(tmp_path)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "broken" in out[0] and "'config' should be an object" in out[0]
    assert cli.main(["resume", "broken", "--archive", str(tmp_path), "--local"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("aiea: error:") and "'config' should be an object" in err[0]


# --------------------------------------------------------------------------- 4 symlinks under reports/

def test_report_symlinks_are_not_followed(client, archive, tmp_path):
    reports = archive / "reports"
    (reports / "real").mkdir(parents=True)
    (reports / "real" / "report.md").write_text("# ok\n")
    (reports / "real" / "passwd.txt").symlink_to("/etc/passwd")
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "report.md").write_text("# secret\n")
    (reports / "linked").symlink_to(outside, target_is_directory=True)
    assert client.get("/reports/real/report.md").status_code == 200
    assert client.get("/reports/real/passwd.txt").status_code == 404
    assert client.get("/reports/linked/report.md").status_code == 404
    assert [r["name"] for r in client.get("/api/reports").json()] == ["real"]


# --------------------------------------------------------------------------- 5 event streams

def test_streams_share_one_scan(archive):
    """Item 5: 20 runs-list streams and 20 streams of one run cost one poller each, not 20."""
    from aiea_service.archive import RunReader
    from api import events

    w = RunWriter.create("shared", RunConfig(**TINY).model_dump(), root=archive)
    calls = {"runs": 0, "run": 0}
    real_summaries, real_events = events._summaries, events.canonical_events

    def counting_summaries(*a):
        calls["runs"] += 1
        return real_summaries(*a)

    def counting_events(*a):
        calls["run"] += 1
        return real_events(*a)

    async def main():
        notifier = events.Notifier()
        hub = events.FeedHub(notifier, poll=0.05)
        runs = [events.runs_stream(archive, set, notifier, poll=0.05, keepalive=0.2, hub=hub) for _ in range(20)]
        one = [events.run_stream(RunReader("shared", archive), 0, notifier, poll=0.05, keepalive=0.2, hub=hub)
               for _ in range(20)]
        for s in runs + one:
            assert "pending" in await s.__anext__()
        await anyio.sleep(0.5)
        for s in runs + one:
            await s.aclose()

    import unittest.mock as um

    try:
        with um.patch.object(events, "_summaries", counting_summaries), \
                um.patch.object(events, "canonical_events", counting_events):
            anyio.run(main)
    finally:
        w.close()
    assert 1 <= calls["runs"] <= 20 and 1 <= calls["run"] <= 20, calls  # ~10 polls in 0.5 s; 20 streams x 10 = 200


def test_stream_caps_and_bad_last_event_id(client, manager, archive):
    run_id = completed(client, manager)
    with client.stream("GET", f"/api/runs/{run_id}/events") as s:
        full = "".join(s.iter_text())
    for bad in ["-5", "abc", "9" * 30, "1.5"]:
        with client.stream("GET", f"/api/runs/{run_id}/events", headers={"Last-Event-ID": bad}) as s:
            assert s.status_code == 200
            assert "".join(s.iter_text()).count("event: evaluation") == full.count("event: evaluation")
        with client.stream("GET", f"/api/runs/{run_id}/events", params={"last_event_id": bad}) as s:
            assert s.status_code == 200
    from api import events

    limits = events.StreamLimits(total=3, per_client=2)
    a, b = limits.acquire("1.2.3.4"), limits.acquire("1.2.3.4")
    assert callable(a) and callable(b) and "per-client" in limits.acquire("1.2.3.4")
    c = limits.acquire("5.6.7.8")
    assert callable(c) and "server's limit" in limits.acquire("9.9.9.9")
    a()
    a()  # twice is harmless
    assert callable(limits.acquire("9.9.9.9"))
    with make_client(archive, manager, max_streams_per_client=1) as capped:
        with capped.stream("GET", "/api/events") as first:
            assert first.status_code == 200
            r = capped.get("/api/events")
            assert r.status_code == 429 and r.headers["Retry-After"], r.text


# --------------------------------------------------------------------------- 6 Ray: unreachable at start, lost later

def test_unreachable_ray_address_keeps_serving_reads(archive, monkeypatch, caplog):
    """Item 6: RAY_ADDRESS naming a cluster that does not answer: the coordinator starts, says so, serves reads,
    queues launches and keeps retrying; it never starts a private Ray instead."""
    import ray

    from api import Settings, create_app

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed once the block ends: nothing listens there
    monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{port}")
    was_up = ray.is_initialized()
    caplog.set_level(logging.WARNING, logger="workers.ray_keeper")
    t0 = time.monotonic()
    with TestClient(create_app(Settings(archive=archive, token=TOKEN))) as c:
        assert time.monotonic() - t0 < 30
        wait_for(lambda: c.get("/api/health").json()["ray"] == "unreachable", timeout=20)
        assert c.get("/api/runs").status_code == 200
        r = c.post("/api/runs", json=TINY, headers=AUTH)
        assert r.status_code == 201 and r.json()["status"] == "pending"
        wait_for(lambda: sum("cannot connect" in m for m in caplog.messages) >= 2, timeout=20)  # retried
        assert ray.is_initialized() == was_up  # no private instance was started instead
    assert any(f"127.0.0.1:{port}" in m for m in caplog.messages)


def test_ray_loss_interrupts_and_resumes_runs(archive, monkeypatch, caplog):
    """Item 6, the keeper's steps with Ray itself stood in for (a TCP listener as the 'GCS'; the real
    loss is benchmarks/ray_checks territory): runs driven at the loss stay resumable (never failed)
    and are resumed after the reconnect; each step is logged."""
    from workers import cluster, ray_keeper
    from workers.manager import RunManager

    gcs = socket.socket()
    gcs.bind(("127.0.0.1", 0))
    gcs.listen()
    address = f"127.0.0.1:{gcs.getsockname()[1]}"
    connects = []

    def fake_connect(self):
        connects.append(time.monotonic())
        if len(connects) == 2:
            raise ConnectionError("not back yet")  # the first reconnect attempt fails, the next one works
        self.gcs_address = address if len(connects) == 1 else None
        with self.manager._lock:
            self.manager._connection = cluster.RayConnection("fake", started=False, private=False)
        self.status, self.reason = "connected", ""

    monkeypatch.setattr(ray_keeper.RayKeeper, "_connect", fake_connect)
    monkeypatch.setattr(ray_keeper, "RETRY_S", (0.05,))
    monkeypatch.setattr(ray_keeper.RayKeeper, "_shutdown_quietly", staticmethod(lambda conn=None: None))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    caplog.set_level(logging.INFO, logger="workers.ray_keeper")
    m = RunManager(archive, evaluator_factory=Factory(delay=0.3), max_concurrent=1)
    keeper = ray_keeper.RayKeeper(m, check_s=0.05, lost_after=2)
    m._keeper = keeper
    keeper.start()
    try:
        run_id = m.launch(RunConfig(**{**TINY, "max_evals": 8}))
        wait_for(lambda: m.handle(run_id).state == "running")
        time.sleep(0.4)
        gcs.close()  # the cluster goes away
        wait_for(lambda: len(connects) >= 3, timeout=20)
        assert m.wait(timeout=60)
        wait_for(lambda: m.handle(run_id).state == "done" and not m.handle(run_id).interrupted, timeout=60)
        assert m.wait(timeout=60)
        from aiea_service.archive import RunReader

        manifest = RunReader(run_id, archive).manifest()
        assert manifest.status == "completed" and manifest.attempts == 2, manifest.history
        assert "failed" not in [h["status"] for h in manifest.history]
        text = "\n".join(caplog.messages)
        for step in ("lost", "interrupting 1 run", "reconnecting", "cannot connect", f"resumed interrupted run {run_id}"):
            assert step in text, (step, text)
    finally:
        m.close(cancel=True, timeout=30)


# --------------------------------------------------------------------------- 15 leftovers of a killed private Ray

def test_a_killed_coordinators_ray_leftovers_are_ended(tmp_path):
    """Item 15: processes still running from the recorded private session (as Ray's agents do after a kill -9
    of the coordinator) are ended at the next start; others, and a live coordinator's, are left alone."""
    import subprocess
    import sys

    from workers import cluster

    session = str(tmp_path / "ray" / "session_2026-12-16_00-00-00_000000_1")
    code = "import time; time.sleep(120)"
    left = subprocess.Popen([sys.executable, "-c", code, f"--session-dir={session}"])
    other = subprocess.Popen([sys.executable, "-c", code, "--session-dir=/tmp/ray/session_someone_else"])
    dead = subprocess.Popen(["true"])
    dead.wait()
    record = tmp_path / ".coordinator-ray.json"
    try:
        record.write_text(json.dumps({"session_dir": session, "pid": other.pid}))  # owner alive: untouched
        assert cluster.reap_recorded(record) == [] and left.poll() is None
        record.write_text(json.dumps({"session_dir": session, "pid": dead.pid}))  # owner gone: its leftovers end
        assert cluster.reap_recorded(record) == [left.pid]
        assert left.wait(10) is not None and other.poll() is None and not record.exists()
        assert cluster.reap_session("/tmp") == []  # never a broad match
    finally:
        for p in (left, other):
            p.kill()
            p.wait()


# --------------------------------------------------------------------------- 7 Host header

def test_host_header_is_checked(archive, manager, monkeypatch):
    from api import Settings, create_app

    monkeypatch.delenv("AIEA_ALLOWED_HOSTS")
    app = create_app(Settings(archive=archive, token=TOKEN, allowed_hosts=["coord.example.org"]), manager=manager)
    with TestClient(app, base_url="http://127.0.0.1:8000") as c:
        for host, code in [("evil.example", 400), ("localhost:8000", 200), ("127.0.0.1:8000", 200),
                           ("[::1]:8000", 200), ("10.1.2.3", 200), ("coord.example.org", 200),
                           ("coord.example.org.evil", 400), ("", 400)]:
            assert c.get("/api/tasks", headers={"Host": host}).status_code == code, host
        assert c.get("/api/health", headers={"Host": "evil.example"}).status_code == 200  # probes
        assert c.post("/api/runs", json=TINY, headers={**AUTH, "Host": "evil.example"}).status_code == 400
    monkeypatch.setenv("AIEA_ALLOWED_HOSTS", "a.example, *.b.example")
    with TestClient(create_app(Settings(archive=archive, token=TOKEN), manager=manager), base_url="http://127.0.0.1") as c:
        assert c.get("/api/tasks", headers={"Host": "a.example"}).status_code == 200
        assert c.get("/api/tasks", headers={"Host": "x.b.example:80"}).status_code == 200
        assert c.get("/api/tasks", headers={"Host": "c.example"}).status_code == 400


# --------------------------------------------------------------------------- 8 non-finite numbers

def test_nan_and_infinity_in_a_body_are_a_422(client):
    for raw in ['{"task": "Walker-v0", "seed": NaN}', '{"task": "Walker-v0", "pop_size": Infinity}',
                '{"task": "Walker-v0", "audit": [-Infinity]}', '{"body": [[NaN]]}']:
        path = "/api/bodies/validate" if "body" in raw else "/api/runs"
        r = client.post(path, content=raw, headers={**AUTH, "Content-Type": "application/json"})
        assert r.status_code == 422, (raw, r.status_code, r.text)
        json.loads(r.text)  # strict JSON


# --------------------------------------------------------------------------- 9, 17, 18 aiea serve's start

def test_serve_start_notes():
    """Items 9 and 18: the wildcard bind warns (open GETs, plain HTTP) and prints the real address; a generated
    token is printed as an export line, with the Ray warning explained."""
    from api.serve import startup_notes

    lines = startup_notes("10.0.0.5", 8123, Path("/srv/a"), "tok", token_generated=True)
    text = "\n".join(lines)
    assert "listening on http://10.0.0.5:8123" in text and "WARNING" in text and "plain HTTP" in text
    assert "export AIEA_API_TOKEN=tok" in text and "Ray" in text
    wild = "\n".join(startup_notes("0.0.0.0", 8000, Path("/srv/a"), "tok", token_generated=False))
    assert "listening on http://0.0.0.0:8000" in wild and "WARNING" in wild and "GET" in wild
    quiet = "\n".join(startup_notes("127.0.0.1", 8000, Path("/srv/a"), "tok", token_generated=False))
    assert "WARNING" not in quiet and "export" not in quiet and "=tok" not in quiet  # issue 30: never printed


def test_private_ray_binds_loopback(monkeypatch):
    """Item 9: the private instance's services get node_ip_address=127.0.0.1."""
    import ray

    from workers import cluster

    seen = {}
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    from ray._private import ray_constants

    monkeypatch.setattr(ray, "init", lambda **kw: seen.update(kw, cluster_mode=ray_constants.ENABLE_RAY_CLUSTER))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.delenv(cluster.JOB_ENV, raising=False)
    cluster.connect(num_cpus=1)
    assert seen["_node_ip_address"] == "127.0.0.1" and seen["cluster_mode"] is False  # else Ray maps it to the host IP


def test_busy_port_is_one_line(tmp_path, capsys):
    """Item 17: one `aiea: error:` line suggesting --port, no traceback."""
    from aiea_service import cli

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert cli.main(["serve", "--port", str(port), "--archive", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("aiea: error:") and "--port" in err[0], err


@pytest.fixture
def restore_loggers():
    saved = {n: (logging.getLogger(n).level, logging.getLogger(n).propagate, list(logging.getLogger(n).handlers))
             for n in ("api", "workers", "aiea_service")}
    yield
    for n, (level, propagate, handlers) in saved.items():
        log = logging.getLogger(n)
        log.setLevel(level)
        log.propagate = propagate
        log.handlers[:] = handlers


def test_serve_configures_logging(tmp_path, capsys, monkeypatch, restore_loggers):
    """Item 14: `aiea serve` shows the coordinator's INFO lines (resumed runs, cannot resume, Ray steps)."""
    from aiea_service import cli
    from api import serve as serve_module

    def fake_make_server(*a, **kw):
        logging.getLogger("api.main").info("resumed 2 orphaned run(s): a, b")
        logging.getLogger("workers.manager").warning("cannot resume c: damaged")
        raise serve_module.ServeError("stopped by the test")

    monkeypatch.setattr(serve_module, "make_server", fake_make_server)
    assert cli.main(["serve", "--archive", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "resumed 2 orphaned run(s)" in err and "cannot resume c" in err and "aiea: error: stopped" in err


# --------------------------------------------------------------------------- 10, 11 pages

def test_docs_have_no_third_party_script_and_pages_have_security_headers(client):
    docs = client.get("/docs")
    assert docs.status_code == 200 and "cdn" not in docs.text.lower()
    assert 'src="/docs/assets/swagger-ui-bundle.js"' in docs.text and "http" not in docs.text.split("<body>")[0]
    redoc = client.get("/redoc")
    assert redoc.status_code == 200 and "http" not in redoc.text.split("<body>")[0]  # served here, no CDN
    assert client.get("/docs/assets/swagger-ui-bundle.js").status_code == 200
    assert client.get("/docs/assets/redoc.standalone.js").status_code == 200
    assert client.get("/docs/assets/..%2Fcore.py").status_code == 404
    for path in ("/", "/docs", "/redoc"):
        h = client.get(path).headers
        assert "frame-ancestors 'none'" in h["content-security-policy"] and "script-src 'self'" in \
            h["content-security-policy"]
        assert h["referrer-policy"] == "no-referrer" and h["x-content-type-options"] == "nosniff"
    assert client.get("/api/tasks").headers["referrer-policy"] == "no-referrer"


# --------------------------------------------------------------------------- 12, 13

def test_reports_is_a_reserved_run_id(client):
    for rid in ("reports", "REPORTS"):
        r = client.post("/api/runs", json={**TINY, "run_id": rid}, headers=AUTH)
        assert r.status_code == 422 and "reserved" in r.text


def test_clients_see_no_paths_or_source_lines(client, manager, archive):
    assert str(archive) not in client.get("/api/health").text
    w = RunWriter.create("crashed", RunConfig(**TINY).model_dump(), root=archive)
    w.set_status("running")
    trace = ('Traceback (most recent call last):\n  File "/home/me/src/aiea_service/control/ppo.py", line 9, in f\n'
             '    model.learn(secret_local_variable)\n    ^^^^^^^^^^^\n'
             'RuntimeError: CUDA out of memory in /home/me/.cache/x.bin')
    w.set_status("failed", error=trace)
    w.close()
    d = client.get("/api/runs/crashed").json()
    assert d["error"] == "RuntimeError: CUDA out of memory in x.bin", d["error"]
    assert all("/home/me" not in (h.get("error") or "") for h in d["history"])
    listed = {r["run_id"]: r for r in client.get("/api/runs").json()["runs"]}["crashed"]
    assert "secret_local_variable" not in listed["error"] and "File " not in listed["error"]


# --------------------------------------------------------------------------- 19, 20

def test_tau_says_why_there_is_none(client, manager):
    run_id = completed(client, manager)
    gens = client.get(f"/api/runs/{run_id}/generations").json()
    assert gens and all(g["tau"] is None and g["tau_note"] for g in gens)
    assert any("3" in g["tau_note"] or "surrogate" in g["tau_note"] for g in gens)


def test_every_run_flag_has_help():
    from aiea_service.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    for cmd in ("run", "serve"):
        missing = [a.option_strings for a in sub.choices[cmd]._actions if a.option_strings and not a.help]
        assert not missing, (cmd, missing)


def test_leftovers_that_renamed_their_title_are_found_by_their_open_logs(tmp_path):
    """Ray's agents rename their process title (``ray::DashboardAgent``), so their command line no longer
    names the session; what still ties them to it is the log files they hold open inside it."""
    import os
    import subprocess
    import sys

    from workers import cluster

    session = tmp_path / "ray" / "session_2026-12-16_00-00-00_000000_2"
    (session / "logs").mkdir(parents=True)
    code = ("import os, sys, time; f = open(os.environ['LOG'], 'w'); sys.stdout.write('ready\\n'); "
            "sys.stdout.flush(); time.sleep(120)")
    agent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                             env={**os.environ, "LOG": str(session / "logs" / "dashboard_agent.out")})
    try:
        assert agent.stdout.readline().strip() == "ready"
        assert str(session) not in " ".join(agent.args)  # nothing on its command line names the session
        assert cluster.reap_session(str(session)) == [agent.pid]
        assert agent.wait(10) is not None
    finally:
        agent.kill()
        agent.wait()
