"""The routers alone, with fakes through ``app.dependency_overrides`` (api/deps.py): how each maps what the
manager, the reader or the frame source does onto status codes, headers and bodies. The real manager and
Ray behind the same routes: test_api.py, test_hardening.py."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from aiea_service.archive import LeaseHeldError, RunExistsError
from api import Settings, create_app
from api.deps import checked_reader, get_frame_source, get_optional_manager
from workers.manager import RayUnavailableError, TooManyRunsError

from .conftest import AUTH, TINY, TOKEN, launch


class FakeManager:
    """What the routes ask of a RunManager; ``launch`` raises ``error`` when one is given."""

    def __init__(self, error: Exception | None = None, cancels: bool = True, ray: str = "connected"):
        self.error, self.cancels, self.ray = error, cancels, ray
        self.calls: list[tuple] = []

    def launch(self, config):
        self.calls.append(("launch", config.task))
        raise self.error

    def cancel(self, run_id: str) -> bool:
        self.calls.append(("cancel", run_id))
        return self.cancels

    def active(self) -> list[str]:
        return ["a", "b"]

    def ray_status(self) -> str:
        return self.ray


class FakeManifest:
    def __init__(self, status: str):
        self.status = status


class FakeReader:
    def __init__(self, run_id: str, status: str = "running"):
        self.run_id, self.status = run_id, status

    def manifest(self) -> FakeManifest:
        return FakeManifest(self.status)


@pytest.fixture
def app(archive):
    """The app without its lifespan (no manager of its own, no Ray): fakes go in through the overrides."""
    return create_app(Settings(archive=archive, token=TOKEN))


def test_without_a_manager_reads_answer_and_writes_are_503(app):
    c = TestClient(app)  # no lifespan: the state of a coordinator still starting
    h = c.get("/api/health").json()
    assert (h["status"], h["active_runs"], h["ray"]) == ("ok", 0, "n/a")
    assert c.get("/api/runs").json() == {"total": 0, "runs": []}
    r = c.post("/api/runs", json=TINY, headers=AUTH)
    assert r.status_code == 503 and "not running" in r.json()["detail"]
    assert c.post("/api/runs", json=TINY).status_code == 401  # the token is checked first


def test_health_shows_the_managers_runs_and_ray(app, archive):
    app.dependency_overrides[get_optional_manager] = lambda: FakeManager(ray="unreachable")
    h = TestClient(app).get("/api/health").json()
    assert (h["active_runs"], h["ray"], h["archive"]) == (2, "unreachable", archive.name)


@pytest.mark.parametrize(("error", "code", "retry", "says"), [
    (TooManyRunsError("32 runs are waiting for a slot"), 429, "30", "32 runs are waiting"),
    (RunExistsError("exists"), 409, None, "is taken"),
    (LeaseHeldError("held"), 409, None, "is taken"),
    (RayUnavailableError("the Ray cluster is not reachable"), 503, None, "not reachable"),
    (RuntimeError("the run manager is closed"), 503, None, "closed"),
])
def test_create_run_maps_the_managers_refusals(app, error, code, retry, says):
    fake = FakeManager(error)
    app.dependency_overrides[get_optional_manager] = lambda: fake
    r = TestClient(app).post("/api/runs", json={**TINY, "run_id": "mine"}, headers=AUTH)
    assert r.status_code == code and says in r.json()["detail"], r.text
    assert r.headers.get("Retry-After") == retry
    assert fake.calls == [("launch", "Walker-v0")]


def test_a_bad_config_never_reaches_the_manager(app):
    fake = FakeManager(RuntimeError("must not be called"))
    app.dependency_overrides[get_optional_manager] = lambda: fake
    c = TestClient(app)
    assert c.post("/api/runs", json={**TINY, "pop_size": 0}, headers=AUTH).status_code == 422
    r = c.post("/api/runs", json={**TINY, "run_id": "reports"}, headers=AUTH)
    assert r.status_code == 422 and "reserved" in r.text
    assert fake.calls == []


@pytest.mark.parametrize(("cancels", "status", "code", "says"), [
    (True, "running", 202, None),
    (False, "completed", 409, "is already completed"),
    (False, "running", 409, "nobody drives it"),  # no live lease in the (empty) folder: an orphan
])
def test_cancel_with_a_fake_reader_and_manager(app, cancels, status, code, says, archive):
    (archive / "r1").mkdir()
    app.dependency_overrides[get_optional_manager] = lambda: FakeManager(cancels=cancels)
    app.dependency_overrides[checked_reader] = lambda: _reader("r1", status, archive)
    r = TestClient(app).post("/api/runs/r1/cancel", headers=AUTH)
    assert r.status_code == code, r.text
    if says is None:
        assert r.json() == {"run_id": "r1", "status": "cancelling"}
    else:
        assert says in r.json()["detail"]


def _reader(run_id: str, status: str, archive):
    reader = FakeReader(run_id, status)
    reader.paths = type("Paths", (), {"run_dir": archive / run_id})()
    return reader


@pytest.mark.parametrize(("error", "retry", "says"), [
    (RuntimeError("a worker died"), "2", "could not be computed on Ray: RuntimeError"),
    (RayUnavailableError("the Ray cluster at 10.0.0.1:6379 is lost"), "10", "is lost"),
])
def test_frames_when_the_source_fails_are_a_503_to_retry(client, manager, error, retry, says):
    """The frame source (a Ray task) swapped for one that fails: 503 with Retry-After; nothing is cached."""
    calls = []

    async def failing(task, body, actions, every):
        calls.append(every)
        raise error

    run_id = launch(client)
    assert manager.wait(timeout=60)
    client.app.dependency_overrides[get_frame_source] = lambda: failing
    for _ in range(2):
        r = client.get(f"/api/runs/{run_id}/designs/0/frames")
        assert r.status_code == 503 and says in r.json()["detail"] and r.headers["Retry-After"] == retry, r.text
    assert calls == [4, 4]  # asked again: a failure is not cached
    assert client.get(f"/api/runs/{run_id}/designs/99/frames").status_code == 404  # no such design: not asked
    assert calls == [4, 4]
