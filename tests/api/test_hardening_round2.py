"""Hardening, round two (issue 30): connection floods, read floods, deep manifests, odd input, a full disk,
the pending cap under concurrency, the token, stream slots, shared archives.

Each test names the issue's item it covers; each failed on the code before the fix.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import resource
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import anyio
import httpx
import pytest
from fastapi.testclient import TestClient

from aiea_service.archive import RunWriter
from aiea_service.config import RunConfig

from .conftest import AUTH, TINY, TOKEN, Factory, launch, wait_for

REPO = Path(__file__).resolve().parents[2]


def make_client(archive, manager, **kwargs) -> TestClient:
    from api import Settings, create_app

    return TestClient(create_app(Settings(archive=archive, token=TOKEN, poll_s=0.05, **kwargs), manager=manager))


def completed(client, manager, **overrides) -> str:
    run_id = launch(client, **overrides)
    assert manager.wait(timeout=60)
    return run_id


@contextlib.contextmanager
def serving(archive, manager, **settings):
    """A real uvicorn server (what ``aiea serve`` runs) on a loopback port; yields its base URL."""
    import io

    from api import Settings
    from api.serve import make_server

    server, sock = make_server(Settings(host="127.0.0.1", port=0, archive=archive, token=TOKEN, poll_s=0.05,
                                        **settings), manager=manager, out=io.StringIO(), log_level="warning")
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, timeout=20)
        yield f"http://127.0.0.1:{sock.getsockname()[1]}", sock.getsockname()[1]
    finally:
        server.should_exit = True
        thread.join(20)
        sock.close()


@contextlib.contextmanager
def descriptors_exhausted():
    """This process has no free file descriptor inside the block (a lowered soft RLIMIT_NOFILE, filled up)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    held = []
    used = len(os.listdir("/proc/self/fd"))
    resource.setrlimit(resource.RLIMIT_NOFILE, (used + 8, hard))
    try:
        while True:
            try:
                held.append(os.open("/dev/null", os.O_RDONLY))
            except OSError as exc:
                assert exc.errno == errno.EMFILE
                break
        yield
    finally:
        for fd in held:
            os.close(fd)
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


# --------------------------------------------------------------------------- 1 connection floods

def test_emfile_is_not_read_as_ray_loss():
    """Item 1: with no descriptor left, the GCS check says "cannot tell" (None), never "unreachable", and the
    keeper does not count it towards a loss; a closed port is still a failure."""
    from workers.ray_keeper import RayKeeper, gcs_reachable

    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(16)
        address = f"127.0.0.1:{listener.getsockname()[1]}"
        keeper = RayKeeper(manager=None, lost_after=2)
        keeper.gcs_address = address
        with descriptors_exhausted():
            answers = [gcs_reachable(address) for _ in range(3)]
            lost = [keeper.check_once() for _ in range(5)]
        assert answers == [None, None, None] and lost == [False] * 5 and keeper._failures == 0
        assert gcs_reachable(address) is True
    keeper.gcs_address = address  # nobody listens there any more
    assert gcs_reachable(address) is False
    assert [keeper.check_once() for _ in range(2)] == [False, True]


def test_idle_connections_are_capped_and_cut_but_streams_are_not(archive, manager):
    """Item 1: at the connection cap a new connection closes the oldest silent one (so a probe still gets
    through a flood of them); when every connection is busy the new one gets a 503 line; a connection that
    sends no complete request head within the deadline is closed; an open event stream outlives it."""
    def head_of(s: socket.socket, wait: float) -> bytes:
        s.settimeout(wait)
        try:
            return s.recv(200)
        except TimeoutError:
            return b"(open)"
        except ConnectionResetError:
            return b""

    with serving(archive, manager, max_connections=16, header_timeout_s=3.0) as (base, port):
        run_id = None
        with httpx.Client(base_url=base, timeout=10) as http:
            run_id = http.post("/api/runs", json=TINY, headers=AUTH).json()["run_id"]
            assert manager.wait(timeout=60)
        idle = [socket.create_connection(("127.0.0.1", port)) for _ in range(40)]
        try:
            time.sleep(1.0)  # all accepted by now, well within the deadline
            with httpx.Client(base_url=base, timeout=10) as probe:  # a fresh connection into the flood
                assert probe.get("/api/health").status_code == 200
            states = [head_of(s, 0.01) for s in idle]
            assert states.count(b"(open)") <= 16 and states[:20].count(b"") == 20, states  # oldest went first
            slow = socket.create_connection(("127.0.0.1", port))
            slow.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n")  # never finishes its head
            time.sleep(3.5)
            assert all(head_of(s, 2) == b"" for s in [*idle, slow])  # every silent one is gone by the deadline
        finally:
            for s in idle:
                s.close()
        busy = []
        try:
            for _ in range(16):  # 16 open event streams: every connection is answering a request
                s = socket.create_connection(("127.0.0.1", port))
                s.sendall(b"GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
                busy.append(s)
            assert all(head_of(s, 5).startswith(b"HTTP/1.1 200") for s in busy)
            extra = socket.create_connection(("127.0.0.1", port))
            assert head_of(extra, 5).startswith(b"HTTP/1.1 503")
            extra.close()
            time.sleep(3.5)  # past the header deadline: the streams are still open
            assert all(head_of(s, 0.05) not in (b"",) for s in busy)
        finally:
            for s in busy:
                s.close()
        time.sleep(0.5)
        with httpx.Client(base_url=base, timeout=10) as http:
            assert http.get(f"/api/runs/{run_id}").json()["status"] == "completed"


def test_a_transient_fault_is_never_a_final_error_on_the_stream(client, manager, monkeypatch):
    """Item 1: while reads fail with EMFILE the stream stays open (no `error` event, no hour-long retry) and
    goes on once they work again."""
    from api import queries

    run_id = completed(client, manager)
    real = queries.batch_files
    failing = {"left": 6}

    def flaky(reader):
        if failing["left"] > 0:
            failing["left"] -= 1
            raise OSError(errno.EMFILE, "Too many open files")
        return real(reader)

    monkeypatch.setattr(queries, "batch_files", flaky)
    with client.stream("GET", f"/api/runs/{run_id}/events") as s:
        text = "".join(s.iter_text())
    assert failing["left"] == 0 and "event: error" not in text and "retry:" not in text, text
    assert text.count("event: evaluation") == 6 and '"status":"completed"' in text


def test_an_interrupted_run_whose_resume_fails_is_retried(archive, factory):
    """Item 1: the keeper resumes an interrupted run; when that fails (EMFILE), it tries again instead of
    leaving the run `running` with nobody driving it."""
    from workers.manager import RunManager
    from workers.ray_keeper import RayKeeper

    w = RunWriter.create("stranded", RunConfig(**TINY).model_dump(), root=archive)
    w.set_status("running")
    w.close()
    m = RunManager(archive, evaluator_factory=factory, max_concurrent=1)
    keeper = RayKeeper(m)
    keeper.status = "connected"
    real_open = RunWriter.open.__func__
    fails = {"left": 1}

    def flaky_open(cls, *a, **kw):
        if fails["left"]:
            fails["left"] -= 1
            raise OSError(errno.EMFILE, "Too many open files")
        return real_open(cls, *a, **kw)

    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(RunWriter, "open", classmethod(flaky_open))
            keeper.interrupted("stranded")
            keeper._after_connect()
            assert m.handle("stranded") is None and keeper._interrupted == {"stranded"}  # kept for a retry
            keeper._after_connect()
        assert m.wait(timeout=60)
        assert m.handle("stranded").summary.status == "completed"
    finally:
        m.close()


# --------------------------------------------------------------------------- 2 read floods

def test_the_runs_index_parses_each_manifest_once_and_pages_in_order(archive):
    """Item 2: listing 120 runs twice parses 120 manifests, not 240; a change re-reads that run only; pages
    are newest first and add up to the whole list."""
    from aiea_service.archive.index import RunIndex
    from api import queries

    for i in range(120):
        RunWriter.create(f"r{i:03d}", RunConfig(**TINY).model_dump(), root=archive).close()
    index = RunIndex(archive)
    first = [e.run_id for e in index.entries()]
    assert index.reads == 120 and first == sorted(first, reverse=True)  # created in order: newest last made
    index.entries()
    assert index.reads == 120
    w = RunWriter.open("r005", root=archive)
    w.set_status("running")
    w.close()
    entries = index.entries()
    assert index.reads == 121 and index.get("r005").manifest.status == "running" and len(entries) == 120
    pages = [queries.list_summaries(archive, set(), limit=50, offset=o) for o in (0, 50, 100)]
    ids = [r["run_id"] for p in pages for r in p["runs"]]
    assert ids == first and all(p["total"] == 120 for p in pages)
    assert queries.run_index(archive).reads <= 121  # the API's listing uses the process's index


def test_a_finished_runs_summary_reads_no_batch_file(client, manager, archive, monkeypatch):
    """Item 2: the writer keeps each run's progress in its manifest, so listing a finished run opens none of
    its batch files; a covered file that changed (truncated) is noticed and the run is damaged."""
    from aiea_service.archive import progress
    from api import queries

    run_id = completed(client, manager)
    before = client.get(f"/api/runs/{run_id}").json()
    queries._progress_cache.clear()
    queries._file_progress.cache_clear()
    opened = []
    real = progress.file_progress
    monkeypatch.setattr(progress, "file_progress", lambda p: opened.append(p) or real(p))
    listed = next(r for r in client.get("/api/runs").json()["runs"] if r["run_id"] == run_id)
    assert opened == [] and (listed["evals_used"], listed["best_reward"], listed["best_eval_id"]) == \
        (before["evals_used"], before["best_reward"], before["best_eval_id"]) and listed["evals_used"] == 6
    batch = sorted((archive / run_id / "evaluations").glob("*.parquet"))[0]
    batch.write_bytes(batch.read_bytes()[:40])  # in place: the folder's mtime stays, as main's cache key did
    queries._progress_cache.clear()  # a restarted coordinator (or a changed folder) looks again
    queries._summary_cache.clear()
    listed = next(r for r in client.get("/api/runs").json()["runs"] if r["run_id"] == run_id)
    assert opened and listed["status"] == "damaged" and batch.name in listed["error"], listed


def test_health_and_tasks_answer_while_every_worker_thread_is_busy(archive, manager):
    """Item 2: /api/health and /api/tasks need no worker thread: they answer while a flood holds them all."""
    release = threading.Event()
    with make_client(archive, manager) as client:
        async def hold_all() -> None:
            limiter = anyio.to_thread.current_default_thread_limiter()
            async with anyio.create_task_group() as tg:
                for _ in range(int(limiter.total_tokens)):
                    tg.start_soon(anyio.to_thread.run_sync, release.wait)

        client.portal.start_task_soon(hold_all)
        time.sleep(0.3)
        answers = []

        def ask():
            answers.append(client.get("/api/health").status_code)
            answers.append(client.get("/api/tasks").status_code)

        t = threading.Thread(target=ask, daemon=True)
        t.start()
        t.join(10)
        busy = t.is_alive()
        release.set()
        t.join(10)
        assert not busy and answers == [200, 200], answers


# --------------------------------------------------------------------------- 3 manifests that cannot be read

def test_a_deeply_nested_manifest_is_a_damaged_run_not_a_500_nor_a_failed_start(archive, manager):
    """Item 3: a 4 KB manifest nested 2,000 deep (RecursionError in json) and one nested 500 deep: both are
    damaged runs in the listing and on their page; the coordinator still starts (orphans resumed)."""
    good = RunWriter.create("good", RunConfig(**TINY).model_dump(), root=archive)
    good.close()
    for name, depth in (("deep2000", 2000), ("deep500", 500)):
        (archive / name).mkdir()
        (archive / name / "manifest.json").write_text('{"format": "aiea-run", "config": ' + "[" * depth +
                                                      "]" * depth + "}")
    with make_client(archive, manager) as client:  # startup resumes orphans: it reads every manifest
        r = client.get("/api/runs")
        assert r.status_code == 200, r.text
        runs = {x["run_id"]: x for x in r.json()["runs"]}
        assert runs["deep2000"]["status"] == runs["deep500"]["status"] == "damaged"
        assert "manifest.json" in runs["deep2000"]["error"] and "deep" in runs["deep2000"]["error"]
        for name in ("deep2000", "deep500"):
            page = client.get(f"/api/runs/{name}")
            assert page.status_code == 200 and page.json()["status"] == "damaged"
            assert client.get(f"/api/runs/{name}/evaluations").status_code == 409


# --------------------------------------------------------------------------- 4 odd input

def test_odd_input_is_a_clear_answer_never_a_500(client, manager, archive):
    """Item 4: Unicode digits in Last-Event-ID, a lone surrogate in a JSON body, a batch file of a foreign
    schema, a copied run folder."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    run_id = completed(client, manager)
    for how in ({"headers": {"Last-Event-ID": "²".encode("latin-1")}}, {"params": {"last_event_id": "١٢"}},
                {"params": {"last_event_id": "³⁴"}}):
        with client.stream("GET", f"/api/runs/{run_id}/events", **how) as s:
            assert s.status_code == 200
            assert "".join(s.iter_text()).count("event: evaluation") == 6  # a bad id: from the start
    r = client.post("/api/runs", content=b'{"task": "\\ud800", "algorithm": "aiea"}', headers={
        **AUTH, "Content-Type": "application/json"})
    assert r.status_code == 422 and r.json()["detail"], r.text
    foreign = completed(client, manager)
    pq.write_table(pa.table({"x": [1, 2], "y": ["a", "b"]}),
                   archive / foreign / "evaluations" / "batch-000099-g00000.parquet")
    r = client.get(f"/api/runs/{foreign}/evaluations")
    assert r.status_code == 409 and "batch-000099-g00000.parquet" in r.json()["detail"], r.text
    assert client.get(f"/api/runs/{foreign}").json()["status"] == "damaged"
    import shutil

    shutil.copytree(archive / run_id, archive / "the-copy")
    listed = client.get("/api/runs").json()["runs"]
    assert [x["run_id"] for x in listed].count(run_id) == 1
    copy = next(x for x in listed if x["run_id"] == "the-copy")
    assert copy["status"] == "damaged" and run_id in copy["error"], copy
    assert client.get("/api/runs/the-copy").json()["status"] == "damaged"


# --------------------------------------------------------------------------- 5 a full disk

def test_a_disk_that_fills_mid_run_fails_the_run_at_once_and_it_is_written_and_resumable_later(
        archive, monkeypatch):
    """Item 5: the disk fills after the first trainings: the run is `failed` at once in the API and on its
    stream (the disk still says `running`), nobody resumes it meanwhile; once space returns the failure is
    written, the batches stored before are untouched, and a resume completes it."""
    from aiea_service.archive import atomic, writer
    from workers import manager as manager_mod
    from workers.manager import RunManager

    full = threading.Event()
    real = atomic.write_atomic

    def write_atomic(final, write, tmp_dir=None):
        if full.is_set():
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(final, write, tmp_dir)

    monkeypatch.setattr(atomic, "write_atomic", write_atomic)
    monkeypatch.setattr(writer, "write_atomic", write_atomic)
    monkeypatch.setattr(manager_mod, "FLUSH_S", 0.2, raising=False)  # (absent on main)
    m = RunManager(archive, evaluator_factory=Factory(delay=0.3), max_concurrent=1)
    try:
        with make_client(archive, m, orphan_check_s=0.2) as client:
            run_id = launch(client, max_evals=8)
            evals = archive / run_id / "evaluations"
            wait_for(lambda: len(list(evals.glob("*.parquet"))) >= 2, timeout=60)
            full.set()
            stored = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in evals.glob("*.parquet")}
            run = wait_for(lambda: (r := client.get(f"/api/runs/{run_id}").json())["status"] == "failed" and r,
                           timeout=30)
            assert "No space left" in run["error"] and "not yet written" in run["error"], run
            with client.stream("GET", f"/api/runs/{run_id}/events") as s:
                text = "".join(s.iter_text())
            assert '"status":"failed"' in text and "event: error" not in text
            assert json.loads((archive / run_id / "manifest.json").read_text())["status"] == "running"
            time.sleep(0.6)  # orphan checks ran meanwhile: they leave it alone
            assert m.handle(run_id).state == "done"
            full.clear()
            wait_for(lambda: json.loads((archive / run_id / "manifest.json").read_text())["status"] == "failed",
                     timeout=30)
            assert {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in evals.glob("*.parquet")
                    if p.name in stored} == stored
            assert client.get(f"/api/runs/{run_id}").json()["status"] == "failed"
            assert client.post(f"/api/runs/{run_id}/resume", headers=AUTH).status_code == 202
            assert m.wait(timeout=60)
            done = client.get(f"/api/runs/{run_id}").json()
            assert done["status"] == "completed" and done["evals_used"] == 8, done
    finally:
        m.close()


# --------------------------------------------------------------------------- 6 the pending cap

def test_simultaneous_launches_never_exceed_the_pending_cap(archive):
    """Item 6: 60 launches at the same moment against 1 slot + 8 waiting places: exactly 9 accepted."""
    from workers.manager import RunManager, TooManyRunsError

    m = RunManager(archive, evaluator_factory=Factory(delay=5.0), max_concurrent=1, max_pending=8)
    barrier = threading.Barrier(60)
    ok, refused, most = [], [], [0]

    def go():
        barrier.wait()
        try:
            ok.append(m.launch(RunConfig(**TINY)))
        except TooManyRunsError:
            refused.append(1)
        most[0] = max(most[0], m.pending())

    try:
        threads = [threading.Thread(target=go) for _ in range(60)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        assert len(ok) == 9 and len(refused) == 51 and most[0] <= 8, (len(ok), len(refused), most)
        assert len([d for d in archive.iterdir() if (d / "manifest.json").exists()]) == 9
    finally:
        m.close(cancel=True)


# --------------------------------------------------------------------------- 7 the token

def test_failed_token_checks_are_rate_limited_per_client_and_overall(archive, manager):
    """Item 7: after 3 wrong tokens a client gets 429 + Retry-After, even with the right one; the overall
    allowance stops many clients together."""
    with make_client(archive, manager, auth_failures_per_client=3, auth_failures_total=1000) as client:
        wrong = {"Authorization": "Bearer nope"}
        codes = [client.post("/api/runs", json=TINY, headers=wrong).status_code for _ in range(5)]
        assert codes == [401, 401, 401, 429, 429], codes
        r = client.post("/api/runs", json=TINY, headers=AUTH)
        assert r.status_code == 429 and int(r.headers["Retry-After"]) >= 1
        assert client.get("/api/health").status_code == 200  # reads are not affected
    from api.security import AuthThrottle

    throttle = AuthThrottle(per_client=100, total=5)
    for i in range(5):
        assert throttle.wait_s(f"10.0.0.{i}") == 0
        throttle.failed(f"10.0.0.{i}")
    assert throttle.wait_s("10.0.0.200") > 0  # a new address too: the overall allowance is used up


def test_the_token_comes_from_a_file_never_a_flag(tmp_path, capsys):
    """Item 7: `--token T` (readable in /proc/PID/cmdline) is refused in one line; --token-file reads it."""
    from aiea_service import cli

    with socket.socket() as busy, pytest.raises(SystemExit) as exit_:  # a taken port: never a server started
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        cli.main(["serve", "--token", "T", "--port", str(busy.getsockname()[1]), "--archive", str(tmp_path / "a")])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--token-file" in err and "readable" in err
    from api.serve import main as serve_main

    (tmp_path / "t").write_text("short")
    assert serve_main(["--token-file", str(tmp_path / "t"), "--archive", str(tmp_path / "a")]) == 2
    assert "at least 16 characters" in capsys.readouterr().err
    assert serve_main(["--token-file", str(tmp_path / "missing"), "--archive", str(tmp_path / "a")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_ray_up_log_is_private_and_readme_token_is_not_secret():
    """Item 7: the `ray up` coordinator log is created mode 600 outside the shared /tmp; README's example
    token is made, not `secret`."""
    import yaml

    cfg = yaml.safe_load((REPO / "deploy" / "ray-up" / "cluster.yaml").read_text())
    serve = next(c for c in cfg["head_start_ray_commands"] if "aiea serve" in c)
    assert "umask 077" in serve and "chmod 600 ~/aiea-serve.log" in serve and "/tmp/aiea-serve.log" not in serve
    readme = (REPO / "README.md").read_text()
    assert "AIEA_API_TOKEN=secret" not in readme


# --------------------------------------------------------------------------- 8 streams, cancel+resume, links, frames, orphans

def test_anonymous_streams_cannot_take_the_slots_kept_for_the_token(archive, manager):
    """Item 8: with 8 slots, 7 anonymous streams (from any number of clients) fill their share; a stream opened
    with the token still gets the 8th; beyond all 8, 429."""
    from api import events

    limits = events.StreamLimits(total=8, per_client=100)
    anon = [limits.acquire(f"10.1.0.{i}") for i in range(7)]
    assert all(callable(a) for a in anon) and "without the API token" in limits.acquire("10.1.0.99")
    assert callable(limits.acquire("10.1.0.99", trusted=True))
    assert "server's limit" in limits.acquire("10.1.0.98", trusted=True)
    anon[0]()
    assert callable(limits.acquire("10.1.0.1"))
    v6 = events.StreamLimits(total=100, per_client=2)  # one host holds a whole IPv6 /64
    assert callable(v6.acquire("2001:db8::1")) and callable(v6.acquire("2001:db8::2"))
    assert "per-client" in v6.acquire("2001:db8::ffff")
    with make_client(archive, manager, max_streams=2, max_streams_per_client=2) as client:
        run_id = completed(client, manager)
        with client.stream("GET", "/api/events") as a, client.stream("GET", "/api/events") as b:
            assert a.status_code == 200 and b.status_code == 200
            assert client.get("/api/events").status_code == 429
        assert client.get(f"/api/runs/{run_id}").status_code == 200


def test_a_resume_sent_during_a_cancel_is_honoured(archive):
    """Item 8: cancel, then resume before the cancel has finished: the run is resumed once it is recorded
    (main acknowledged the resume and dropped it: the run stayed cancelled)."""
    from workers.manager import RunManager

    gate = threading.Event()

    class SlowStop(Factory):
        def __call__(self, manager):
            ev = super().__call__(manager)
            real = ev.evaluate

            def evaluate(requests, progress=None):
                if ev.cancel.is_set():
                    gate.wait(10)  # the cancel takes its time (in-flight trainings being cancelled)
                return real(requests, progress)

            ev.evaluate = evaluate
            return ev

    m = RunManager(archive, evaluator_factory=SlowStop(delay=0.2), max_concurrent=1)
    try:
        with make_client(archive, m) as client:
            run_id = launch(client, max_evals=8)
            wait_for(lambda: client.get(f"/api/runs/{run_id}").json()["evals_used"] >= 1, timeout=60)
            assert client.post(f"/api/runs/{run_id}/cancel", headers=AUTH).json()["status"] == "cancelling"
            r = client.post(f"/api/runs/{run_id}/resume", headers=AUTH)
            assert r.status_code == 202 and r.json()["status"] == "resuming", r.text
            gate.set()
            wait_for(lambda: client.get(f"/api/runs/{run_id}").json()["status"] == "completed", timeout=60)
            history = [h["status"] for h in client.get(f"/api/runs/{run_id}").json()["history"]]
            assert "cancelled" in history and history[-1] == "completed", history
    finally:
        m.close()


def test_a_hard_link_in_reports_is_not_served(client, archive, tmp_path):
    """Item 8: a hard link inside reports/ to a file elsewhere is neither listed nor served."""
    outside = tmp_path / "private.html"
    outside.write_text("<p>private</p>")
    (archive / "reports" / "linked").mkdir(parents=True)
    os.link(outside, archive / "reports" / "linked" / "report.html")
    (archive / "reports" / "real").mkdir()
    (archive / "reports" / "real" / "report.html").write_text("<p>ok</p>")
    assert client.get("/reports/linked/report.html").status_code == 404
    assert client.get("/reports/real/report.html").status_code == 200
    assert [r["name"] for r in client.get("/api/reports").json()] == ["real"]


def test_frame_jobs_reserve_cpu():
    """Item 8: an animation's Ray task is accounted for in Ray's CPU scheduling (it reserved 0 before)."""
    from workers.frames import frames_task

    assert frames_task._default_options["num_cpus"] > 0


def test_a_run_orphaned_by_another_coordinators_crash_is_picked_up(archive, manager):
    """Item 8: a writer on the same archive (another coordinator) dies mid-run: this coordinator resumes the
    run within its orphan check, without a restart."""
    code = ("import os, sys\nfrom aiea_service.archive import RunWriter\n"
            "w = RunWriter.create('other', dict(" + ", ".join(f"{k}={v!r}" for k, v in TINY.items()) +
            ", seed=0), root=sys.argv[1], seeds=0)\nw.set_status('running')\nos._exit(0)  # killed: no release\n")
    with make_client(archive, manager, orphan_check_s=0.3) as client:
        subprocess.run([sys.executable, "-c", code, str(archive)], check=True, timeout=120, cwd=REPO)
        assert (archive / "other" / "lease.json").exists()
        run = wait_for(lambda: (r := client.get("/api/runs/other").json())["status"] == "completed" and r,
                       timeout=60)
        assert run["evals_used"] == 6


# --------------------------------------------------------------------------- 9 a private Ray's ports

@pytest.mark.slow
def test_a_private_ray_takes_none_of_rays_fixed_ports():
    """Item 9: the private local instance (``aiea run``, ``aiea serve``) listens on free ports only: not the
    dashboard agent's 52365, nor 8265, 6379, 10001, 44217, 44227, so a user's own head keeps them."""
    code = ("import os, subprocess\nfrom workers import cluster\nc = cluster.connect(num_cpus=1)\n"
            "import psutil\npids = {p.pid for p in psutil.Process().children(recursive=True)} | {os.getpid()}\n"
            "out = subprocess.run(['ss', '-ltnpH'], capture_output=True, text=True).stdout\n"
            "ports = sorted({int(l.split()[3].rsplit(':', 1)[1]) for l in out.splitlines()\n"
            "                if any(f'pid={p},' in l for p in pids)})\n"
            "print('PORTS', ports)\nc.close()\n")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=REPO,
                         env=env).stdout
    ports = json.loads(next(ln for ln in out.splitlines() if ln.startswith("PORTS")).split(" ", 1)[1])
    assert len(ports) >= 5, ports  # GCS, raylet, agents... were seen
    assert not set(ports) & {52365, 8265, 6379, 10001, 44217, 44227}, ports


# --------------------------------------------------------------------------- 10 partitions with the documented settings

def test_the_documented_heads_carry_the_testbeds_failure_detection():
    """Item 10: the `ray start --head` of deploy/ray-up and the KubeRay head start with the failure-detection
    settings the testbed measured (deploy/testbed/testbed.py FAST_DETECTION), not Ray's minutes-long ones."""
    import re

    import yaml

    sys.path.insert(0, str(REPO / "deploy" / "testbed"))
    try:
        from testbed import FAST_DETECTION
    finally:
        sys.path.pop(0)
    ray_up = yaml.safe_load((REPO / "deploy" / "ray-up" / "cluster.yaml").read_text())
    head = next(c for c in ray_up["head_start_ray_commands"] if "ray start --head" in c)
    assert json.loads(re.search(r"--system-config='([^']*)'", head).group(1)) == FAST_DETECTION
    kuberay = yaml.safe_load((REPO / "deploy" / "kuberay" / "raycluster.yaml").read_text())
    assert json.loads(kuberay["spec"]["headGroupSpec"]["rayStartParams"]["system-config"]) == FAST_DETECTION
