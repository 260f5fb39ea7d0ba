"""`aiea bench ppo --bodies G`: body-steps/s of batched PPO and where the time goes."""

import json

import pytest

from aiea_service.cli import main


@pytest.mark.slow  # a PPO benchmark through the CLI
def test_bench_ppo_bodies_json(capsys):
    assert main(["bench", "ppo", "--bodies", "2", "--updates", "1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["path"] == "batched" and res["bodies"] == 2
    assert res["env_steps"] == 2 * 128  # body-steps of the timed update
    assert res["env_steps_per_s"] > 0
    assert set(res["split_ms_per_env_step"]) == {"simulator", "policy", "other", "learner"}
    assert res["split_s"]["simulator"] > 0 and res["split_s"]["learner"] > 0


@pytest.mark.parametrize("argv, message", [
    (["--bodies", "0"], "--bodies must be positive"),
    (["--bodies", "2", "--stock"], "does not combine with --bodies"),
])
def test_bench_ppo_bodies_bad_input(capsys, argv, message):
    assert main(["bench", "ppo", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("aiea: error: ") and message in err[0]
