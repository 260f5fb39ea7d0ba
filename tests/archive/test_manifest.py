"""Run manifest: contents, status life cycle, atomic updates, config forms."""

import dataclasses
import json
import os

import pydantic
import pytest

from aiea_service.archive import (
    SCHEMA_VERSION,
    ArchiveError,
    RunExistsError,
    RunNotFoundError,
    RunWriter,
    StatusTransitionError,
    read_manifest,
)
from aiea_service.archive.manifest import code_version


def test_new_run_manifest_holds_config_seeds_versions_times(writer):
    m = json.loads(writer.paths.manifest.read_text())
    assert m["format"] == "aiea-run" and m["run_id"] == "run-1" and m["status"] == "pending"
    assert m["config"] == {"task": "Walker-v0", "algorithm": "aiea", "seed": 7}
    assert m["seeds"] == {"run": 7} and m["code_version"] == "test" and m["schema_version"] == SCHEMA_VERSION
    assert m["created_at"].endswith("+00:00") and m["history"] == [{"status": "pending", "at": m["created_at"]}]
    assert sorted(p.name for p in writer.paths.run_dir.iterdir()) == [
        ".lease.lock", ".staging", "evaluations", "lease.json", "manifest.json", "policies"]


def test_status_life_cycle(root, writer):
    with pytest.raises(StatusTransitionError, match="pending: it can move to running"):
        writer.set_status("completed")
    writer.set_status("running")
    with pytest.raises(StatusTransitionError, match="needs an error message"):
        writer.set_status("failed")
    writer.set_status("failed", error="PPO diverged")
    m = read_manifest(writer.paths.manifest)
    assert (m.status, m.error, m.attempts) == ("failed", "PPO diverged", 1) and m.finished_at
    writer.close()
    with RunWriter.open("run-1", root=root, heartbeat_thread=False) as w:  # resume a failed run
        w.set_status("running")
        assert (w.manifest.attempts, w.manifest.error, w.manifest.finished_at) == (2, None, None)
        w.set_status("running")  # resumed again after a crash that left it `running`
        w.set_status("cancelled")
        w.set_status("running")
        w.set_status("completed", summary={"best_reward": 3.5, "evals_used": 100})
        with pytest.raises(StatusTransitionError, match="completed: it can move to nothing"):
            w.set_status("running")
        with pytest.raises(StatusTransitionError, match="unknown run status"):
            w.set_status("done")
    m = read_manifest(root / "run-1" / "manifest.json")
    assert m.status == "completed" and m.summary == {"best_reward": 3.5, "evals_used": 100} and m.attempts == 4
    assert [h["status"] for h in m.history] == ["pending", "running", "failed", "running", "running", "cancelled",
                                                "running", "completed"]


def test_status_update_is_atomic(writer, monkeypatch):
    before = writer.paths.manifest.read_bytes()

    def boom(*a, **k):
        raise OSError("interrupted")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        writer.set_status("running")
    monkeypatch.undo()
    assert writer.paths.manifest.read_bytes() == before and writer.manifest.status == "pending"
    assert not list(writer.paths.staging.iterdir())


def test_config_forms_and_refusals(root):
    class Cfg(pydantic.BaseModel):
        task: str = "Walker-v0"
        seed: int = 3

    @dataclasses.dataclass
    class DCfg:
        task: str = "Carrier-v0"
        seed: int = 4

    for i, (cfg, seed) in enumerate([(Cfg(), 3), (DCfg(), 4)]):
        with RunWriter.create(f"cfg-{i}", cfg, root=root, version="test", heartbeat_thread=False) as w:
            assert w.manifest.seeds == {"run": seed} and w.manifest.config["seed"] == seed
    with RunWriter.create("seeds", {}, root=root, seeds={"run": 1, "ppo": 2}, version="t", heartbeat_thread=False) as w:
        assert w.manifest.seeds == {"run": 1, "ppo": 2}
    for bad in ({"x": float("nan")}, {"x": object()}, [1, 2]):
        with pytest.raises(ValueError):
            RunWriter.create("bad", bad, root=root, version="test")
    with pytest.raises(ValueError, match="seeds"):
        RunWriter.create("bad", {}, root=root, seeds="7", version="test")
    assert not (root / "bad").exists()


def test_create_twice_and_open_missing(root, writer):
    with pytest.raises(RunExistsError):
        RunWriter.create("run-1", {}, root=root)
    with pytest.raises(RunNotFoundError):
        RunWriter.open("nope", root=root)


def test_manifest_of_another_schema_version_is_refused(root, writer):
    writer.close()
    m = json.loads(writer.paths.manifest.read_text())
    writer.paths.manifest.write_text(json.dumps({**m, "schema_version": SCHEMA_VERSION + 1}))
    with pytest.raises(ArchiveError, match="schema version"):
        RunWriter.open("run-1", root=root)
    assert not (writer.paths.run_dir / "lease.json").exists()  # the lease was given back


def test_code_version_names_the_package():
    assert code_version().startswith("aiea-service ")
