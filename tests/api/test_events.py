"""Server-Sent Events: canonical order and ids, Last-Event-ID resumption, ids stable across coordinator
restarts and for runs written by another process, live streams, keep-alives, the runs-list stream."""

from __future__ import annotations

import json
import threading

import anyio

from aiea_service.archive import RunReader, RunWriter
from aiea_service.config import RunConfig

from .conftest import AUTH, TINY, TOKEN, InstantEvaluator, launch


def parse(text: str) -> list[dict]:
    """SSE wire text -> [{id, event, data}] (comments as {"comment": ...})."""
    out = []
    for block in text.split("\n\n"):
        if not block.strip():
            continue
        ev: dict = {"id": None}
        for line in block.split("\n"):
            if line.startswith(":"):
                ev["comment"] = line[1:].strip()
            else:
                key, _, value = line.partition(": ")
                ev[key] = int(value) if key == "id" else json.loads(value) if key == "data" else value
        out.append(ev)
    return out


def numbered(events: list[dict]) -> list[dict]:
    return [e for e in events if e["id"] is not None]


def stream(client, run_id: str, **kwargs) -> list[dict]:
    r = client.get(f"/api/runs/{run_id}/events", **kwargs)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
    assert r.headers["cache-control"] == "no-cache"
    return parse(r.text)


def test_events_in_canonical_order(client, manager, archive):
    run_id = launch(client, max_evals=6, audit=[1])
    assert manager.wait(timeout=60)
    events = stream(client, run_id)
    ids = [e["id"] for e in numbered(events)]
    assert ids == list(range(1, len(ids) + 1))
    last = events[-1]
    assert last["event"] == "status" and last["id"] is None
    assert last["data"] == {"status": "completed", "evals_used": 6, "budget": 6,
                            "best_reward": client.get(f"/api/runs/{run_id}").json()["best_reward"]}

    reader = RunReader(run_id, archive)
    rows = [r for r in reader.table().to_pylist() if r["kind"] in ("real", "audit")]
    evals = [e["data"] for e in events if e["event"] == "evaluation"]
    assert [(e["eval_id"], e["kind"]) for e in evals] == [(r["eval_id"], r["kind"]) for r in rows]  # file order
    assert {e["kind"] for e in evals} == {"real", "audit"}
    assert set(evals[0]) == {"eval_id", "generation", "kind", "status", "real_reward", "body"}
    gens = [e for e in numbered(events) if e["event"] == "generation"]
    assert [g["data"]["generation"] for g in gens] == [g["generation"] for g in reader.manifest().generations]
    for g in gens:  # each generation's event follows its own evaluations and precedes the next ones
        before = [e["data"]["generation"] for e in numbered(events) if e["event"] == "evaluation" and e["id"] < g["id"]]
        after = [e["data"]["generation"] for e in numbered(events) if e["event"] == "evaluation" and e["id"] > g["id"]]
        assert all(x <= g["data"]["generation"] for x in before) and all(x > g["data"]["generation"] for x in after)
    assert gens[-1]["data"] == {"generation": gens[-1]["data"]["generation"], "evals_used": 6, "budget": 6,
                                "best_reward": last["data"]["best_reward"]}


def test_last_event_id_resumes_exactly_after_it(client, manager):
    run_id = launch(client)
    assert manager.wait(timeout=60)
    full = numbered(stream(client, run_id))
    n = len(full)
    for k in (0, 1, 4, n - 1, n, n + 5):
        rest = stream(client, run_id, headers={"Last-Event-ID": str(k)})
        assert numbered(rest) == full[k:], k
        assert rest[-1]["event"] == "status"  # a status follows, with no id
        assert numbered(stream(client, run_id, params={"last_event_id": k})) == full[k:]
    # the header (what a browser sends on its own reconnect) wins over the URL it first opened
    both = stream(client, run_id, params={"last_event_id": 1}, headers={"Last-Event-ID": "3"})
    assert numbered(both) == full[3:]


def test_ids_survive_a_coordinator_restart(client, manager, archive, factory):
    from fastapi.testclient import TestClient

    from api import Settings, create_app
    from workers.manager import RunManager

    run_id = launch(client, max_evals=8)
    assert manager.wait(timeout=60)
    before = stream(client, run_id)
    fresh = RunManager(archive, evaluator_factory=factory)
    try:
        with TestClient(create_app(Settings(archive=archive, token="other"), manager=fresh)) as again:
            assert stream(again, run_id) == before
            assert numbered(stream(again, run_id, headers={"Last-Event-ID": "5"})) == numbered(before)[5:]
    finally:
        fresh.close()


def test_live_stream_equals_the_stream_after_the_end(client, manager, factory):
    factory.delay = 0.03
    run_id = launch(client, max_evals=8)
    live = stream(client, run_id)  # opened while the run goes on; the server closes it at the end
    assert manager.wait(timeout=60)
    after = stream(client, run_id)
    assert numbered(live) == numbered(after)
    statuses = [e["data"]["status"] for e in live if e["event"] == "status"]
    assert statuses[-1] == "completed" and len(statuses) > 2  # sent on connect and on every change
    counts = [e["data"]["evals_used"] for e in live if e["event"] == "status"]
    assert counts == sorted(counts) and counts[-1] == 8


def test_runs_written_by_another_process_stream_the_same(client, archive):
    """A run driven outside the coordinator (as `aiea run` does: start_run with its own evaluator)."""
    from aiea_service.runs import start_run

    config = RunConfig(**TINY, run_id="cli-run")
    done = threading.Event()

    def cli():
        try:
            start_run(config, archive, evaluator=InstantEvaluator(delay=0.03))
        finally:
            done.set()

    thread = threading.Thread(target=cli)
    thread.start()
    try:
        while not (archive / "cli-run" / "manifest.json").exists():
            done.wait(0.01)
        live = stream(client, "cli-run")
    finally:
        thread.join(60)
    assert live[-1]["data"]["status"] == "completed"
    assert numbered(live) == numbered(stream(client, "cli-run"))
    from api.events import canonical_events

    _, canonical = canonical_events(RunReader("cli-run", archive))
    assert [(e["id"], e["event"], e["data"]) for e in numbered(live)] == [(e.id, e.event, e.data) for e in canonical]


def test_snapshots_only_ever_append(archive, manager):
    """Polls racing a fast writer: every snapshot is a prefix of every later one."""
    from api.events import canonical_events

    run_id = manager.launch(RunConfig(**{**TINY, "max_evals": 30}))
    reader = RunReader(run_id, archive)
    snaps = []
    while manager.handle(run_id).state != "done":
        snaps.append([(e.id, e.event, e.data) for e in canonical_events(reader)[1]])
    snaps.append([(e.id, e.event, e.data) for e in canonical_events(reader)[1]])
    assert len(snaps) > 3
    final = snaps[-1]
    assert len(final) == 30 + len(reader.manifest().generations)
    for s in snaps:
        assert s == final[: len(s)]


def test_keepalive_and_the_runs_list_stream(archive):
    from api import events

    cfg = RunConfig(**TINY).model_dump()
    done = RunWriter.create("done-run", cfg, root=archive)
    done.set_status("running")
    done.set_status("completed")
    done.close()
    writer = RunWriter.create("live-run", cfg, root=archive)
    notifier = events.Notifier()

    async def first(agen, n):
        out = []
        async for chunk in agen:
            out.append(chunk)
            if len(out) == n:
                break
        await agen.aclose()
        return out

    async def main():
        notifier.bind(None)
        one = await first(events.run_stream(RunReader("live-run", archive), 0, notifier, poll=0.02,
                                            keepalive=0.1), 3)
        assert parse(one[0])[0]["data"]["status"] == "pending"
        assert one[1:] == [events.KEEPALIVE, events.KEEPALIVE]

        runs = events.runs_stream(archive, set, notifier, poll=0.02, keepalive=0.1)
        chunk = await runs.__anext__()
        assert [(e["event"], e["data"]["run_id"]) for e in parse(chunk)] == [("run", "live-run")]  # unfinished only
        assert await runs.__anext__() == events.KEEPALIVE
        writer.set_status("running")
        changed = parse(await runs.__anext__())
        assert [(e["data"]["run_id"], e["data"]["status"]) for e in changed] == [("live-run", "running")]
        await runs.aclose()

    try:
        anyio.run(main)
    finally:
        writer.close()


def test_the_manager_wakes_streams_early(manager, archive):
    """With a 30 s poll the stream still follows the run: the manager's listener wakes it."""
    from fastapi.testclient import TestClient

    from api import Settings, create_app

    with TestClient(create_app(Settings(archive=archive, token=TOKEN, poll_s=30.0), manager=manager)) as slow:
        run_id = slow.post("/api/runs", json=TINY, headers=AUTH).json()["run_id"]
        live = stream(slow, run_id)
    assert live[-1]["data"]["status"] == "completed"
