"""``aiea export``: a run's best robot leaves the system as plain files (docs/first-hour.md).

The export's ``policy.zip`` is read with plain ``stable_baselines3.PPO.load`` (no aiea code) and
replayed closed loop in our simulator with the exported observation statistics: it must score the
stored fitness exactly (the simulator is deterministic and evaluation episodes use float32 actions).
Set ``AIEA_EVOGYM_PYTHON`` to a Python with evogym 2.0 and stable-baselines3 (numpy 1 or 2) to also
load the zip there and run the exported ``run_in_evogym.py``.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import zipfile

import numpy as np
import pytest

from aiea_service.cli import main

pytestmark = pytest.mark.slow  # trains (tiny PPO runs)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("archive")
    assert main(["run", "--task", "Walker-v0", "--pop-size", "2", "--max-evals", "3", "--ppo-updates", "2",
                 "--ppo-steps", "32", "--eval-every", "1", "--local", "--archive", str(root), "--run-id", "tiny",
                 "--quiet", "--json"]) == 0
    return root


def _replay(folder):
    """Closed-loop return of the exported policy in our simulator, as a user would write it."""
    from stable_baselines3 import PPO

    from aiea_service.tasks.runner import TaskBatch

    meta = json.loads((folder / "export.json").read_text())
    norm = json.loads((folder / "vecnormalize.json").read_text())
    model = PPO.load(folder / "policy.zip", device="cpu")
    tb = TaskBatch(meta["task"], [np.array(json.loads((folder / "body.json").read_text()))],
                   seeds=[meta["reset_seed"]])
    obs = tb.reset()[:, : tb.obs_dims[0]]
    mean, var = np.array(norm["mean"]), np.array(norm["var"])
    total, acts = 0.0, []
    for _ in range(tb.spec.max_steps):
        x = np.clip((obs - mean) / np.sqrt(var + norm["epsilon"]), -norm["clip_obs"], norm["clip_obs"])
        action, _ = model.predict(x.astype(np.float32), deterministic=True)
        env_action = np.clip(np.asarray(action, np.float64) + meta["action_offset"], 0.6, 1.6).astype(np.float32)
        acts.append(env_action[0])
        r = tb.step(env_action.astype(np.float64))
        total += float(r.reward[0])
        obs = r.obs[:, : tb.obs_dims[0]]
        if r.terminated[0] or r.truncated[0]:
            break
    return meta, total, np.array(acts)


def test_export_best_loads_with_plain_ppo_and_replays_to_its_fitness(tiny_run, tmp_path, capsys):
    from aiea_service.archive import RunReader

    out = tmp_path / "best"
    assert main(["export", "tiny", "--archive", str(tiny_run), "--out", str(out), "--json"]) == 0
    meta = json.loads(capsys.readouterr().out)
    best = RunReader("tiny", root=tiny_run).best_real()
    assert meta["eval_id"] == best["eval_id"] and meta["fitness"] == best["real_reward"]
    assert sorted(p.name for p in out.iterdir()) == sorted(meta["files"])
    assert np.array_equal(np.array(json.loads((out / "body.json").read_text())), best["body"])
    assert np.array_equal(np.load(out / "actions.npy"), best["actions"])
    _, ret, acts = _replay(out)
    assert ret == meta["fitness"]
    assert np.array_equal(acts, best["actions"])  # the policy's own episode is the stored a*
    from PIL import Image

    assert Image.open(out / "robot.gif").n_frames > 10


def test_export_zip_has_no_numpy2_only_pickles(tiny_run, tmp_path):
    """Numpy 2 pickles arrays as numpy._core.*, which numpy < 1.26 cannot import (EvoGym's envs)."""
    from aiea_service.export import export_run

    export_run("tiny", tiny_run, tmp_path, eval_id=1, gif=False)
    with zipfile.ZipFile(tmp_path / "policy.zip") as z:
        assert {"data", "policy.pth", "policy.optimizer.pth"} <= set(z.namelist())
        data = z.read("data")
        for value in json.loads(data).values():
            if isinstance(value, dict) and ":serialized:" in value:
                import base64

                raw = base64.b64decode(value[":serialized:"])
                assert b"numpy._core" not in raw and b"numpy.core" not in raw and b"aiea_service" not in raw
    from stable_baselines3 import PPO

    model = PPO.load(io.BytesIO((tmp_path / "policy.zip").read_bytes()), device="cpu")
    assert model.clip_range(1.0) == 0.1 and model.n_steps == 32  # the training's settings, not SB3's defaults
    _, ret, _ = _replay(tmp_path)
    assert ret == json.loads((tmp_path / "export.json").read_text())["fitness"]


def test_export_bad_input_is_one_line(tiny_run, tmp_path, capsys):
    assert main(["export", "tiny", "--archive", str(tiny_run), "--out", str(tmp_path / "x"), "--eval", "99"]) == 2
    assert capsys.readouterr().err.strip() == "aiea: error: run 'tiny' has no eval id 99"
    assert main(["export", "nope", "--archive", str(tiny_run), "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.strip().startswith("aiea: error: no run 'nope'")
    (tmp_path / "file").write_text("")
    assert main(["export", "tiny", "--archive", str(tiny_run), "--out", str(tmp_path / "file")]) == 2
    assert "is not a folder" in capsys.readouterr().err


@pytest.mark.skipif(not os.environ.get("AIEA_EVOGYM_PYTHON"), reason="AIEA_EVOGYM_PYTHON (evogym 2.0 + SB3) not set")
def test_export_runs_in_evogym(tiny_run, tmp_path):
    from aiea_service.export import export_run

    meta = export_run("tiny", tiny_run, tmp_path, gif=False)
    py = os.environ["AIEA_EVOGYM_PYTHON"]
    out = subprocess.run([py, str(tmp_path / "run_in_evogym.py"), str(tmp_path), "--json"], capture_output=True,
                         text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["steps"] == meta["steps"]
    assert abs(got["evogym_return"] - meta["fitness"]) < 0.05 * max(1.0, abs(meta["fitness"]))
