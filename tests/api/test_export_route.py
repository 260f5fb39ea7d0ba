"""``GET /api/runs/{run_id}/export``: the dashboard's "Download best robot" (the zip of ``aiea export``)."""

from __future__ import annotations

import io
import json
import zipfile

import anyio
import pytest

from .conftest import launch, wait_for


def test_export_of_a_missing_eval_is_a_404(client):
    run_id = launch(client)
    wait_for(lambda: client.get(f"/api/runs/{run_id}").json()["status"] == "completed")
    r = client.get(f"/api/runs/{run_id}/export", params={"eval_id": 999})
    assert r.status_code == 404 and "no eval id 999" in r.json()["detail"]
    assert client.get(f"/api/runs/{run_id}/export", params={"eval_id": -1}).status_code == 422
    assert client.get("/api/runs/no-such-run/export").status_code == 404


@pytest.mark.slow  # trains a tiny run
def test_export_zip_holds_a_plain_sb3_policy_of_the_best(archive, manager):
    from fastapi.testclient import TestClient
    from stable_baselines3 import PPO

    from aiea_service.archive import RunReader
    from aiea_service.cli import main
    from api import Settings, create_app
    from api.routes.export import get_export_source
    from workers.export import export_zip

    from .conftest import TOKEN

    assert main(["run", "--task", "Walker-v0", "--pop-size", "2", "--max-evals", "2", "--ppo-updates", "1",
                 "--ppo-steps", "16", "--eval-every", "1", "--local", "--archive", str(archive), "--run-id", "tiny",
                 "--quiet"]) == 0
    built = []

    async def in_thread(task, run_id, row, policy):  # the Ray task's function, without Ray
        built.append(row["eval_id"])
        return await anyio.to_thread.run_sync(export_zip, task, run_id, row, policy)

    app = create_app(Settings(archive=archive, token=TOKEN, poll_s=0.05), manager=manager)
    app.dependency_overrides[get_export_source] = lambda: in_thread
    with TestClient(app) as c:
        r = c.get("/api/runs/tiny/export")
        assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
        best = RunReader("tiny", root=archive).best_real()
        assert f'filename="tiny-eval{best["eval_id"]}.zip"' in r.headers["content-disposition"]
        z = zipfile.ZipFile(io.BytesIO(r.content))
        folder = f"tiny-eval{best['eval_id']}/"
        assert {n.removeprefix(folder) for n in z.namelist()} >= {"body.json", "actions.npy", "policy.zip",
                                                                  "vecnormalize.json", "robot.gif", "run_in_evogym.py"}
        meta = json.loads(z.read(folder + "export.json"))
        assert meta["fitness"] == best["real_reward"]
        model = PPO.load(io.BytesIO(z.read(folder + "policy.zip")), device="cpu")
        assert model.observation_space.shape[0] == len(json.loads(z.read(folder + "vecnormalize.json"))["mean"])
        assert c.get("/api/runs/tiny/export").content == r.content and len(built) == 1  # kept, not rebuilt
