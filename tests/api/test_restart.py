"""kill -9 of the coordinator mid-run, then a restart: the run resumes and completes, nothing lost or repeated."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from aiea_service.archive import RunReader

TOKEN = "restart-test-token"
ROOT = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(archive: Path, port: int, log: Path) -> subprocess.Popen:
    env = dict(os.environ, AIEA_API_TOKEN=TOKEN, RAY_USAGE_STATS_ENABLED="0")
    env.pop("RAY_ADDRESS", None)
    proc = subprocess.Popen([sys.executable, "-m", "api.serve", "--host", "127.0.0.1", "--port", str(port),
                             "--archive", str(archive), "--ray-cpus", "2"], cwd=ROOT, env=env,
                            stdout=log.open("ab"), stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"coordinator exited with {proc.returncode}: {log.read_text()[-2000:]}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=2).status_code == 200:
                return proc
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    proc.kill()
    raise AssertionError("coordinator did not come up: " + log.read_text()[-2000:])


def _wait(port: int, run_id: str, pred, timeout: float) -> dict:
    deadline = time.monotonic() + timeout
    run = None
    while time.monotonic() < deadline:
        try:
            run = httpx.get(f"http://127.0.0.1:{port}/api/runs/{run_id}", timeout=5).json()
            if pred(run):
                return run
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise AssertionError(f"timed out; last state {json.dumps(run)[:500]}")


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # the coordinator and everything it started (its private Ray)
    except ProcessLookupError:
        pass
    proc.wait(30)


@pytest.mark.slow
def test_kill_9_mid_run_then_restart_resumes_and_completes(tmp_path):
    archive, log = tmp_path / "archive", tmp_path / "coordinator.log"
    port = _free_port()
    proc = _start(archive, port, log)
    config = dict(task="Walker-v0", algorithm="aiea", seed=3, pop_size=2, max_evals=5, ppo_updates=1, ppo_steps=16,
                  eval_every=1)
    try:
        r = httpx.post(f"http://127.0.0.1:{port}/api/runs", json=config, timeout=30,
                       headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 201, r.text
        run_id = r.json()["run_id"]
        _wait(port, run_id, lambda run: run["evals_used"] >= 2, 240)  # generation 0 done, more to come
    finally:
        proc.send_signal(signal.SIGKILL)  # the coordinator alone, mid-run: no clean-up of any kind
        proc.wait(30)
    time.sleep(1)
    before = RunReader(run_id, archive)
    assert before.manifest().status == "running"
    stored_before = sorted(before.eval_ids())
    assert len(stored_before) < 5

    proc = _start(archive, port, log)
    try:
        run = _wait(port, run_id, lambda run: run["status"] in ("completed", "failed", "cancelled"), 300)
        assert run["status"] == "completed", run
        assert run["evals_used"] == 5
    finally:
        _kill_group(proc)
    reader = RunReader(run_id, archive)
    assert reader.check() == []
    table = reader.table().to_pylist()
    real = [r["eval_id"] for r in table if r["kind"] == "real"]
    assert sorted(real) == list(range(5))  # each evaluation exactly once: nothing lost, nothing duplicated
    assert set(stored_before) <= set(real)
    m = reader.manifest()
    assert m.attempts == 2  # started once, resumed once by the restarted coordinator
    assert [h["status"] for h in m.history][-1] == "completed"
