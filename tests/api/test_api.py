"""The REST coordinator against docs/api-contract.md, with a fake (instant) evaluator behind the RunManager,
plus one real end-to-end run on Ray whose frames come from a Ray task."""

from __future__ import annotations

import io
import threading
import time

import anyio
import httpx
import numpy as np
import pyarrow.parquet as pq
import pytest

from aiea_service.archive import RunReader, RunWriter
from aiea_service.tasks import TASKS

from .conftest import AUTH, TINY, TOKEN, launch, wait_for

GOOD_BODY = [[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]]


def completed_run(client, manager, **overrides) -> str:
    run_id = launch(client, **overrides)
    assert manager.wait([run_id], timeout=60)
    assert client.get(f"/api/runs/{run_id}").json()["status"] == "completed"
    return run_id


# --------------------------------------------------------------------------- meta

def test_health_and_tasks(client, archive):
    h = client.get("/api/health").json()
    assert h["status"] == "ok" and h["active_runs"] == 0 and h["archive"] == archive.name and h["version"]
    tasks = client.get("/api/tasks").json()
    assert [t["id"] for t in tasks] == list(TASKS)  # the whole catalogue, in its order
    walker = next(t for t in tasks if t["id"] == "Walker-v0")
    assert walker == {"id": "Walker-v0", "difficulty": "easy", "max_steps": 500, "budget": 100}


def test_validate_body(client):
    r = client.post("/api/bodies/validate", json={"body": GOOD_BODY, "task": "Walker-v0"}, headers=AUTH)
    assert r.status_code == 200
    assert r.json() == {"valid": True, "error": None, "actuators": 22, "obs_dim": 74, "act_dim": 22}
    no_task = client.post("/api/bodies/validate", json={"body": GOOD_BODY}, headers=AUTH).json()
    assert no_task["valid"] and no_task["obs_dim"] is None and no_task["act_dim"] is None
    split = [[3, 0, 3, 0, 0]] + [[0] * 5] * 4  # two pieces: invalid, with the reason, not a 4xx
    r = client.post("/api/bodies/validate", json={"body": split}, headers=AUTH)
    assert r.status_code == 200 and r.json()["valid"] is False and "connected" in r.json()["error"]
    assert r.json()["actuators"] == 2
    bad_code = client.post("/api/bodies/validate", json={"body": [[7] * 5] * 5}, headers=AUTH).json()
    assert not bad_code["valid"] and "invalid voxel code" in bad_code["error"]
    ragged = client.post("/api/bodies/validate", json={"body": [[3, 3], [3]]}, headers=AUTH).json()
    assert not ragged["valid"]
    for malformed in ({"body": "abc"}, {"body": [["a"]]}, {}, {"body": GOOD_BODY, "extra": 1},
                      {"body": GOOD_BODY, "task": "Nope-v9"}):
        r = client.post("/api/bodies/validate", json=malformed, headers=AUTH)
        assert r.status_code == 422, malformed
    assert "unknown task" in str(client.post("/api/bodies/validate", json={"body": GOOD_BODY, "task": "Walker-v9"},
                                             headers=AUTH).json()["detail"])


# --------------------------------------------------------------------------- auth, limits, 4xx

def test_every_post_needs_the_token(client, manager):
    run_id = completed_run(client, manager)
    posts = [("/api/bodies/validate", {"body": GOOD_BODY}), ("/api/runs", TINY),
             (f"/api/runs/{run_id}/cancel", None), (f"/api/runs/{run_id}/resume", None)]
    for path, body in posts:
        for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": f"Basic {TOKEN}"},
                        {"Authorization": TOKEN}):
            r = client.post(path, json=body, headers=headers)
            assert r.status_code == 401, (path, headers, r.text)
            assert r.headers["www-authenticate"] == "Bearer" and "token" in r.json()["detail"]
    assert len(client.get("/api/runs").json()["runs"]) == 1  # nothing was launched
    # GETs are open; the event stream accepts a token without needing it
    assert client.get("/api/runs").status_code == 200
    assert client.get(f"/api/runs/{run_id}/events", params={"token": "whatever"}).status_code == 200


def test_bad_configs_are_422_with_the_reason(client):
    cases = {
        "max_evals": {**TINY, "max_evals": 1},
        "unknown task": {**TINY, "task": "Flyer-v0"},
        "extra": {**TINY, "learning_rate": 0.1},
        "pop_size": {**TINY, "pop_size": 1},
        "algorithm": {**TINY, "algorithm": "cmaes"},
        "audit generations": {**TINY, "audit": [0]},
        "run id": {**TINY, "run_id": "../escape"},
    }
    for reason, body in cases.items():
        r = client.post("/api/runs", json=body, headers=AUTH)
        assert r.status_code == 422, (reason, r.text)
        assert reason in str(r.json()["detail"]).lower() or reason in r.text, (reason, r.text)
    r = client.post("/api/runs", content=b"{not json", headers={**AUTH, "content-type": "application/json"})
    assert r.status_code == 422
    assert client.get("/api/runs").json()["total"] == 0


def test_oversize_body_is_413(client):
    big = {"body": [[0] * 5] * 5, "task": "x" * 70_000}
    r = client.post("/api/bodies/validate", json=big, headers=AUTH)
    assert r.status_code == 413 and "larger than" in r.json()["detail"]
    chunks = (b" " * 1000 for _ in range(100))  # no Content-Length: counted while read
    r = client.post("/api/runs", content=chunks, headers={**AUTH, "content-type": "application/json"})
    assert r.status_code == 413


def test_unknown_runs_and_traversal_ids(client, archive, manager):
    (archive.parent / "secret").mkdir()
    (archive.parent / "secret" / "manifest.json").write_text("{}")
    for path in ("/api/runs/nope", "/api/runs/nope/evaluations", "/api/runs/nope/best", "/api/runs/nope/generations",
                 "/api/runs/nope/archive.parquet", "/api/runs/nope/events", "/api/runs/nope/designs/0/frames"):
        r = client.get(path)
        assert r.status_code == 404 and "no run" in r.json()["detail"], path
    for action in ("cancel", "resume"):
        assert client.post(f"/api/runs/nope/{action}", headers=AUTH).status_code == 404
    # (a bare ".." would be resolved by the client itself: /api/runs/../events is /api/events)
    for raw in ("%2E%2E", "..%2Fsecret", "%2E%2E%2Fsecret", "a..b", ".hidden", "x%00y", "-x", "a%5Cb",
                "%2Fetc%2Fpasswd", "x" * 200):
        for tail in ("", "/evaluations", "/archive.parquet", "/events"):
            r = client.get(f"/api/runs/{raw}{tail}")
            assert r.status_code in (404, 422), (raw, tail, r.status_code)
    r = client.get("/api/runs/%2E%2E/archive.parquet")
    assert r.status_code in (404, 422) and b"PAR1" not in r.content
    for path in ("/reports/../archive/x", "/reports/%2E%2E/secret/manifest.json", "/reports/a/..%2F..%2Fsecret"):
        assert client.get(path).status_code == 404


def test_bad_query_params_are_422(client, manager):
    run_id = completed_run(client, manager)
    bad = [("/api/runs", {"limit": 0}), ("/api/runs", {"limit": 1001}), ("/api/runs", {"offset": -1}),
           ("/api/runs", {"status": "bogus"}), ("/api/runs", {"algorithm": "cmaes"}),
           (f"/api/runs/{run_id}/evaluations", {"limit": 5000}), (f"/api/runs/{run_id}/evaluations", {"kind": "x"}),
           (f"/api/runs/{run_id}/evaluations", {"sort": "body"}), (f"/api/runs/{run_id}/evaluations", {"order": "up"}),
           (f"/api/runs/{run_id}/evaluations", {"generation": -1}),
           (f"/api/runs/{run_id}/designs/0/frames", {"every": 0}), (f"/api/runs/{run_id}/designs/0/frames",
                                                                   {"every": 51}),
           (f"/api/runs/{run_id}/designs/-1/frames", {})]  # bad last_event_id: from the start
    for path, params in bad:
        assert client.get(path, params=params).status_code == 422, (path, params)


# --------------------------------------------------------------------------- runs

def test_create_list_and_read_a_run(client, manager, archive):
    r = client.post("/api/runs", json={**TINY, "run_id": "my-run"}, headers=AUTH)
    assert r.status_code == 201 and r.headers["location"] == "/api/runs/my-run"
    s = r.json()
    assert s["run_id"] == "my-run" and s["managed"] and s["status"] in ("pending", "running")
    assert s["config"]["pop_size"] == 2 and s["budget"] == 6
    assert client.post("/api/runs", json={**TINY, "run_id": "my-run"}, headers=AUTH).status_code == 409
    assert manager.wait(timeout=60)
    other = completed_run(client, manager, algorithm="ga", seed=3)

    d = client.get("/api/runs/my-run").json()
    assert d["status"] == "completed" and d["evals_used"] == 6 and d["generations"] >= 2 and not d["managed"]
    assert not d["writer_live"] and d["error"] is None and d["attempts"] == 1
    assert [h["status"] for h in d["history"]] == ["pending", "running", "completed"]
    assert d["summary"]["status"] == "completed" and d["summary"]["best_eval_id"] == d["best_eval_id"]

    listing = client.get("/api/runs").json()
    assert listing["total"] == 2 and [x["run_id"] for x in listing["runs"]] == [other, "my-run"]  # newest first
    assert [x["run_id"] for x in client.get("/api/runs", params={"algorithm": "ga"}).json()["runs"]] == [other]
    assert client.get("/api/runs", params={"task": "Carrier-v0"}).json() == {"total": 0, "runs": []}
    assert client.get("/api/runs", params={"status": "completed", "limit": 1, "offset": 1}).json()["runs"][0][
        "run_id"] == "my-run"

    ev = client.get("/api/runs/my-run/evaluations").json()
    rows = RunReader("my-run", archive).table().to_pylist()
    assert ev["total"] == len(rows) and ev["offset"] == 0 and ev["limit"] == 100
    assert [e["candidate_id"] for e in ev["items"]] == sorted(e["candidate_id"] for e in ev["items"])
    real = client.get("/api/runs/my-run/evaluations", params={"kind": "real", "sort": "real_reward",
                                                               "order": "desc"}).json()
    assert real["total"] == 6 and all(e["kind"] == "real" for e in real["items"])
    rewards = [e["real_reward"] for e in real["items"]]
    assert rewards == sorted(rewards, reverse=True) and real["items"][0]["eval_id"] == d["best_eval_id"]
    assert np.array(real["items"][0]["body"]).shape == (5, 5)
    gen1 = client.get("/api/runs/my-run/evaluations", params={"generation": 1, "limit": 2, "offset": 1}).json()
    assert gen1["limit"] == 2 and len(gen1["items"]) <= 2 and all(e["generation"] == 1 for e in gen1["items"])
    by_eval = client.get("/api/runs/my-run/evaluations", params={"sort": "eval_id", "limit": 1000}).json()["items"]
    ids = [e["eval_id"] for e in by_eval]
    assert ids[:6] == list(range(6)) and all(i is None for i in ids[6:])  # surrogate rows (no eval id) last
    assert client.get("/api/runs/my-run/evaluations", params={"offset": 10**6}).json()["items"] == []

    gens = client.get("/api/runs/my-run/generations").json()
    assert [g["generation"] for g in gens] == list(range(len(gens))) and gens[-1]["evals_used"] == 6
    assert gens[0]["n_real"] == 2 and gens[0]["n_candidates"] == 2 and gens[0]["tau"] is None
    assert sum(g["n_real"] for g in gens) == 6 and all(g["n_candidates"] >= g["n_selected"] for g in gens)
    assert max(g["max_real"] for g in gens) == d["best_reward"] == gens[-1]["best_reward"]

    best = client.get("/api/runs/my-run/best").json()
    assert best["eval_id"] == d["best_eval_id"] and best["real_reward"] == d["best_reward"]
    a = np.array(best["actions"])
    assert a.shape == (best["steps"], best["actuators"]) == (8, int(np.isin(best["body"], (3, 4)).sum()))

    r = client.get("/api/runs/my-run/archive.parquet")
    assert r.status_code == 200 and r.headers["content-type"] == "application/vnd.apache.parquet"
    assert 'attachment; filename="my-run.parquet"' == r.headers["content-disposition"]
    t = pq.read_table(io.BytesIO(r.content))
    assert t.num_rows == len(rows) and t.schema.names == RunReader("my-run", archive).table().schema.names


def test_tau_when_a_generation_has_three_scored_reals(client, manager, archive):
    """Generation 1 of an 8-body AIEA run over 24 evaluations selects ceil(0.6 * (1 - 8/24) * 8) = 4 scored
    candidates, so it has a tau: Kendall's tau-b (scipy's, an independent oracle) of score vs real reward over
    them; a generation with fewer than 3 such pairs has none, and says why."""
    from scipy.stats import kendalltau

    run_id = completed_run(client, manager, pop_size=8, max_evals=24)
    gens = client.get(f"/api/runs/{run_id}/generations").json()
    rows = RunReader(run_id, archive).table().to_pylist()
    with_tau = []
    for g in gens:
        mine = [r for r in rows if r["generation"] == g["generation"]]
        score = {r["candidate_id"]: r["score"] for r in mine if r["kind"] == "surrogate"}
        reward = {r["candidate_id"]: r["real_reward"] for r in mine if r["kind"] == "real" and r["status"] == "ok"}
        chosen = sorted({r["candidate_id"] for r in mine if r["kind"] in ("surrogate", "real") and r["selected"]})
        pairs = [(score[c], reward[c]) for c in chosen if c in score and c in reward]
        if len(pairs) < 3:
            assert g["tau"] is None and g["tau_note"], g
            continue
        expected = kendalltau(*zip(*pairs)).statistic
        assert np.isfinite(expected) and g["tau"] == pytest.approx(expected, abs=1e-12) and g["tau_note"] is None, g
        with_tau.append((g["generation"], g["tau"]))
    assert 1 in dict(with_tau) and any(abs(t) < 1 for _, t in with_tau), gens  # not only the all-or-nothing +-1


def test_best_404_and_frames_404_before_any_real_row(client, archive, factory):
    factory.kwargs["fail_eval_ids"] = (0, 1)
    run_id = launch(client, pop_size=2, max_evals=2)
    client.app.state.manager.wait(timeout=60)
    assert client.get(f"/api/runs/{run_id}").json()["evals_used"] == 2
    r = client.get(f"/api/runs/{run_id}/best")
    assert r.status_code == 404 and "no successful" in r.json()["detail"]
    assert "failed" in client.get(f"/api/runs/{run_id}/designs/0/frames").json()["detail"]
    assert client.get(f"/api/runs/{run_id}/designs/7/frames").status_code == 404
    failed = client.get(f"/api/runs/{run_id}/evaluations", params={"kind": "real"}).json()["items"]
    assert {e["status"] for e in failed} == {"failed"} and "fake failure" in failed[0]["error"]


def test_frames_send_the_static_world_once(client, manager, factory):
    """The all-FIXED world (Carrier-v0's ground) comes once in ``world``; frames hold only what moves (the robot
    and the package), and together they are the full per-frame geometry of rollout_geometry."""
    from aiea_service.render import rollout_geometry
    from api.deps import get_frame_source
    from workers.frames import rollout_frames

    factory.kwargs["steps"] = 40
    async def frames_here(task, body, actions, every):  # the Ray task's body, without Ray
        return await anyio.to_thread.run_sync(rollout_frames, task, body, actions, every)

    client.app.dependency_overrides[get_frame_source] = lambda: frames_here
    run_id = completed_run(client, manager, task="Carrier-v0", max_evals=2)
    best = client.get(f"/api/runs/{run_id}/best").json()
    r = client.get(f"/api/runs/{run_id}/designs/{best['eval_id']}/frames", params={"every": 8})
    assert r.status_code == 200, r.text
    f = r.json()
    assert [fr["step"] for fr in f["frames"]] == [0, 8, 16, 24, 32, 40] and f["steps"] == 40
    world = f["world"]
    assert world and {p["object"] for p in world} == {"ground"} and {p["material"] for p in world} == {5}
    for fr in f["frames"]:
        objs = [p["object"] for p in fr["polygons"]]
        assert "ground" not in objs and "package" in objs and "robot" in objs
        assert len(fr["robot_com"]) == 2
    assert all(c == round(c, 4) for p in world + f["frames"][-1]["polygons"] for q in p["corners"] for c in q)

    # the same rollout without the split: every frame is world + its moving polygons, and the package moves
    full = rollout_geometry("Carrier-v0", np.asarray(best["body"]), np.asarray(best["actions"]), every=8)
    assert len(full) == len(f["frames"])
    for old, new in zip(full, f["frames"], strict=True):
        static = [p for p in old["polygons"] if p["object"] == "ground"]
        moving = [p for p in old["polygons"] if p["object"] != "ground"]
        assert len(static) == len(world) and len(moving) == len(new["polygons"])
        np.testing.assert_allclose([p["corners"] for p in static], [p["corners"] for p in world], atol=1e-4)
        np.testing.assert_allclose([p["corners"] for p in moving], [p["corners"] for p in new["polygons"]],
                                   atol=1e-4)
        assert [p["object"] for p in moving] == [p["object"] for p in new["polygons"]]
    package = [[p["corners"] for p in fr["polygons"] if p["object"] == "package"] for fr in f["frames"]]
    assert package[0] != package[-1]  # the package is a moving object: it stays in the frames
    again = client.get(f"/api/runs/{run_id}/designs/{best['eval_id']}/frames", params={"every": 8})
    assert again.content == r.content  # cached


def test_cancel_mid_run_then_resume(client, manager, factory, archive):
    factory.delay = 0.15
    run_id = launch(client, pop_size=2, max_evals=10)
    wait_for(lambda: client.get(f"/api/runs/{run_id}").json()["evals_used"] >= 3)
    r = client.post(f"/api/runs/{run_id}/cancel", headers=AUTH)
    assert r.status_code == 202 and r.json() == {"run_id": run_id, "status": "cancelling"}
    assert manager.wait([run_id], timeout=30)
    d = client.get(f"/api/runs/{run_id}").json()
    assert d["status"] == "cancelled" and 3 <= d["evals_used"] < 10 and not d["writer_live"]
    reader = RunReader(run_id, archive)
    assert reader.check() == []
    ids = [e for e in reader.table(["eval_id"]).column("eval_id").to_pylist() if e is not None]
    assert len(ids) == len(set(ids)) == d["evals_used"]
    assert client.post(f"/api/runs/{run_id}/cancel", headers=AUTH).status_code == 409  # finished

    factory.delay = 0.0
    r = client.post(f"/api/runs/{run_id}/resume", headers=AUTH)
    assert r.status_code == 202 and r.json() == {"run_id": run_id, "status": "resuming"}
    assert manager.wait([run_id], timeout=60)
    d = client.get(f"/api/runs/{run_id}").json()
    assert d["status"] == "completed" and d["evals_used"] == 10 and d["attempts"] == 2
    assert reader.check() == []
    r = client.post(f"/api/runs/{run_id}/resume", headers=AUTH)
    assert r.status_code == 409 and "completed" in r.json()["detail"]


def test_cancel_while_queued(archive, factory):
    from fastapi.testclient import TestClient

    from api import Settings, create_app
    from workers.manager import RunManager

    factory.delay = 0.2
    manager = RunManager(archive, evaluator_factory=factory, max_concurrent=1)
    try:
        with TestClient(create_app(Settings(archive=archive, token=TOKEN), manager=manager)) as client:
            first, second = launch(client, max_evals=20), launch(client)
            assert client.get(f"/api/runs/{second}").json()["status"] == "pending"
            assert client.post(f"/api/runs/{second}/cancel", headers=AUTH).status_code == 202
            assert client.post(f"/api/runs/{first}/cancel", headers=AUTH).status_code == 202
            assert manager.wait(timeout=30)
            assert {client.get(f"/api/runs/{r}").json()["status"] for r in (first, second)} == {"cancelled"}
    finally:
        manager.close()


def test_cli_runs_are_listed_read_only(client, archive):
    from aiea_service.config import RunConfig

    cfg = RunConfig(**TINY)
    writer = RunWriter.create("cli-run", cfg.model_dump(), root=archive, seeds={"run": 0})  # a live writer: us
    try:
        writer.set_status("running")
        s = client.get("/api/runs").json()["runs"][0]
        assert s["run_id"] == "cli-run" and s["status"] == "running" and s["writer_live"] and not s["managed"]
        for action in ("cancel", "resume"):
            r = client.post(f"/api/runs/cli-run/{action}", headers=AUTH)
            detail = r.json()["detail"]
            assert r.status_code == 409 and ("another process" in detail or "elsewhere" in detail), detail
        assert RunReader("cli-run", archive).manifest().status == "running"
    finally:
        writer.close()
    # its writer is gone now: an orphan, which the coordinator does not cancel but can resume
    r = client.post("/api/runs/cli-run/cancel", headers=AUTH)
    assert r.status_code == 409 and "resume it first" in r.json()["detail"]
    assert client.post("/api/runs/cli-run/resume", headers=AUTH).status_code == 202
    assert client.app.state.manager.wait(timeout=60)
    assert client.get("/api/runs/cli-run").json()["status"] == "completed"


def test_orphans_are_resumed_on_startup(archive, manager):
    from fastapi.testclient import TestClient

    from aiea_service.config import RunConfig
    from api import Settings, create_app

    RunWriter.create("orphan", RunConfig(**TINY).model_dump(), root=archive).close()  # its writer died: pending
    with TestClient(create_app(Settings(archive=archive, token=TOKEN), manager=manager)) as client:
        assert manager.handle("orphan") is not None
        assert manager.wait(timeout=60)
        assert client.get("/api/runs/orphan").json()["status"] == "completed"


def test_reports_and_dashboard(client, archive):
    assert client.get("/api/reports").json() == []
    d = archive / "reports" / "walker-study"
    d.mkdir(parents=True)
    (d / "report.md").write_text("# Walker study\n")
    (d / "report.json").write_text("{}")
    (d / "notes.py").write_text("print('no')")
    (archive / "reports" / "empty").mkdir()
    reports = client.get("/api/reports").json()
    assert [(r["name"], r["url"]) for r in reports] == [("walker-study", "/reports/walker-study/report.md")]
    r = client.get(reports[0]["url"])
    assert r.status_code == 200 and r.text == "# Walker study\n"
    assert r.headers["content-type"].startswith("text/markdown")
    (d / "report.html").write_text("<!DOCTYPE html><title>Walker study</title><h1>Walker study</h1>")
    reports = client.get("/api/reports").json()  # the browser page, once there is one
    assert [(r["name"], r["url"]) for r in reports] == [("walker-study", "/reports/walker-study/report.html")]
    r = client.get(reports[0]["url"])
    assert r.status_code == 200 and "<h1>Walker study</h1>" in r.text
    assert r.headers["content-type"] == "text/html; charset=utf-8"
    assert "script-src" not in r.headers["content-security-policy"]  # default-src 'none': no script runs
    assert "default-src 'none'" in r.headers["content-security-policy"]
    assert r.headers["x-content-type-options"] == "nosniff"
    assert client.get("/reports/walker-study/report.md").headers["content-type"].startswith("text/markdown")
    assert client.get("/reports/walker-study/report.json").status_code == 200
    assert client.get("/reports/walker-study/notes.py").status_code == 404
    (archive / "secret.html").write_text("<p>outside the report folder</p>")
    for path in ("/reports/walker-study/..%2F..%2Fsecret.html", "/reports/..%2Fsecret.html/x",
                 "/reports/%2E%2E/secret.html", "/reports/walker-study/%2E%2E", "/reports/walker-study/.report.html"):
        r = client.get(path)
        assert r.status_code == 404 and "outside" not in r.text, path
    assert client.get("/api/runs").json()["total"] == 0  # reports/ is not a run
    page = client.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert client.get("/docs").status_code == 200
    spec = client.get("/openapi.json").json()
    ops = {op["operationId"] for methods in spec["paths"].values() for op in methods.values()}
    assert ops == {"health", "list_tasks", "list_algorithms", "validate_body", "create_run", "list_runs", "get_run", "cancel_run",
                   "resume_run", "list_evaluations", "get_best", "list_generations", "get_frames",
                   "download_archive", "run_events", "all_events", "list_reports", "export_run", "estimate_run",
                   "list_presets"}


def test_serve_on_a_real_socket(archive, manager, capsys):
    """make_server (what serve() runs): bound before start, the URL (without the given token), REST and both
    streams over TCP."""
    from api import Settings
    from api.serve import dashboard_url, make_server

    out = io.StringIO()
    server, sock = make_server(Settings(host="127.0.0.1", port=0, archive=archive, token=TOKEN), manager=manager,
                               out=out, log_level="warning")
    port = sock.getsockname()[1]
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, timeout=20)
        assert f"http://127.0.0.1:{port}/" in out.getvalue()
        assert TOKEN not in out.getvalue()  # issue 30 item 7: a token the operator set is never printed
        base = f"http://127.0.0.1:{port}"
        with httpx.Client(base_url=base, timeout=10) as http:
            assert http.get("/api/health").json()["status"] == "ok"
            assert http.post("/api/runs", json=TINY).status_code == 401
            with http.stream("GET", "/api/events") as stream:
                run_id = http.post("/api/runs", json=TINY, headers=AUTH).json()["run_id"]
                for line in stream.iter_lines():
                    if line.startswith("data:") and run_id in line:
                        break
            assert manager.wait(timeout=60)
            with http.stream("GET", f"/api/runs/{run_id}/events") as stream:
                text = "".join(stream.iter_text())
            assert text.count("event: evaluation") == 6 and '"status":"completed"' in text
    finally:
        server.should_exit = True
        thread.join(20)
        sock.close()
    assert dashboard_url("0.0.0.0", 8000, "t", "r1") == "http://127.0.0.1:8000/#/runs/r1?token=t"
    assert dashboard_url("::", 8000, "t") == "http://[::1]:8000/#?token=t"


def test_token_from_the_environment(monkeypatch, archive):
    from api import Settings, create_app
    from api.security import resolve_token

    monkeypatch.setenv("AIEA_API_TOKEN", "from-env")
    assert create_app(Settings(archive=archive), manager=object()).state.token == "from-env"
    monkeypatch.delenv("AIEA_API_TOKEN")
    a, b = resolve_token(), resolve_token()
    assert a != b and len(a) >= 32


# --------------------------------------------------------------------------- end to end on Ray

@pytest.mark.slow
def test_end_to_end_on_ray_with_frames(ray_session, archive):
    """The default evaluator (PPO as Ray tasks, the simulator pool) and frames from a Ray task."""
    from fastapi.testclient import TestClient

    from api import Settings, create_app
    from workers.manager import RunManager

    manager = RunManager(archive, max_concurrent=1)  # default factory: RayEvaluator on the session's Ray
    try:
        with TestClient(create_app(Settings(archive=archive, token=TOKEN), manager=manager)) as client:
            cfg = {"task": "Walker-v0", "pop_size": 2, "max_evals": 2, "ppo_updates": 1, "ppo_steps": 16,
                   "eval_every": 1}
            run_id = launch(client, **cfg)
            t0 = time.monotonic()
            assert manager.wait([run_id], timeout=240)
            d = client.get(f"/api/runs/{run_id}").json()
            assert d["status"] == "completed" and d["evals_used"] == 2, d
            real = client.get(f"/api/runs/{run_id}/evaluations", params={"kind": "real"}).json()["items"]
            assert all(e["worker"] and e["status"] == "ok" for e in real)
            best = client.get(f"/api/runs/{run_id}/best").json()
            r = client.get(f"/api/runs/{run_id}/designs/{best['eval_id']}/frames", params={"every": 50})
            assert r.status_code == 200, r.text
            f = r.json()
            assert (f["run_id"], f["eval_id"], f["task"], f["every"]) == (run_id, best["eval_id"], "Walker-v0", 50)
            steps = [fr["step"] for fr in f["frames"]]
            assert steps[0] == 0 and steps == sorted(steps) and f["steps"] == steps[-1] <= best["steps"]
            robot = [p for p in f["frames"][0]["polygons"] if p["object"] == "robot"]
            assert len(robot) == int((np.array(best["body"]) > 0).sum())
            assert all(len(p["corners"]) == 4 for p in robot) and len(f["frames"][0]["robot_com"]) == 2
            assert any(p["material"] == 5 for p in f["world"])  # the terrain, sent once
            assert not any(p["object"] == "ground" for fr in f["frames"] for p in fr["polygons"])
            again = client.get(f"/api/runs/{run_id}/designs/{best['eval_id']}/frames", params={"every": 50})
            assert again.content == r.content  # from the cache
            print(f"end-to-end run {time.monotonic() - t0:.1f} s")
    finally:
        manager.close()


def test_shutdown_records_nothing_and_the_next_start_resumes(archive):
    """The coordinator's shutdown (RunManager.close(detach=True)): the runs stop, nothing is recorded (the
    run stays 'running' on disk, a queued one 'pending', leases released), and the next manager resumes both."""
    from aiea_service.config import RunConfig
    from workers.manager import RunManager

    from .conftest import Factory

    config = dict(task="Walker-v0", algorithm="ga", pop_size=2, max_evals=4, ppo_updates=1, ppo_steps=16)
    first = RunManager(archive, evaluator_factory=Factory(delay=0.3), max_concurrent=1)
    running = first.launch(RunConfig(**config, seed=1))
    queued = first.launch(RunConfig(**config, seed=2))
    wait_for(lambda: len(RunReader(running, archive).eval_ids()) >= 1)
    first.close(detach=True, timeout=30)
    assert not first.active()
    for run_id, status in ((running, "running"), (queued, "pending")):
        reader = RunReader(run_id, archive)
        assert reader.manifest().status == status  # no cancellation, no failure recorded
        assert reader.lease() is None or reader.lease().stale_reason() is not None  # free for the next driver
    stored = RunReader(running, archive).eval_ids()

    second = RunManager(archive, evaluator_factory=Factory(), max_concurrent=2)
    try:
        assert sorted(second.resume_orphans()) == sorted([running, queued])
        assert second.wait(timeout=60)
    finally:
        second.close()
    for run_id in (running, queued):
        reader = RunReader(run_id, archive)
        assert reader.manifest().status == "completed" and reader.check() == []
        assert sorted(i for i in reader.eval_ids()) == [0, 1, 2, 3]
    assert stored <= RunReader(running, archive).eval_ids()
