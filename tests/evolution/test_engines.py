"""Runs with either PPO engine: an interrupted-and-resumed run equals an uninterrupted one (real
tiny PPO), a resume keeps the engine the run was made with, and old manifests read as sb3."""

import json

import numpy as np
import pytest

from aiea_service.config import RunConfig, stored_config
from aiea_service.evolution.evaluator import LocalEvaluator, RealRequest, default_group_size, group_requests
from aiea_service.runs import resume_run, start_run, verify_run
from tests.test_runs import rows

ENGINES = ["sb3", "batched"]


class Crash(Exception):
    pass


class Recording(LocalEvaluator):
    """The real local evaluator; records what it trained and, with ``crash_after``, dies once that
    many results are stored (mid-group under ``batched``: the rest of the group is lost)."""

    def __init__(self, crash_after=None):
        super().__init__()
        self.crash_after, self.stored, self.engines, self.trained = crash_after, 0, set(), []

    def evaluate(self, requests, progress=None):
        self.engines |= {r.settings.engine for r in requests}
        self.trained += [r.eval_id for r in requests]

        def keep(res):
            progress(res)
            self.stored += 1
            if self.stored == self.crash_after:
                raise Crash("killed")

        return super().evaluate(requests, progress=keep)


@pytest.mark.slow  # real PPO, three runs
@pytest.mark.parametrize("engine", ENGINES)
def test_interrupted_and_resumed_equals_uninterrupted(tmp_path, engine):
    cfg = RunConfig(task="Walker-v0", algorithm="ga", seed=2, pop_size=4, max_evals=5, ppo_updates=2, ppo_steps=16,
                    eval_every=2, ppo_engine=engine, run_id="e")
    start_run(cfg, tmp_path / "ref", evaluator=Recording())
    with pytest.raises(Crash):
        start_run(cfg, tmp_path / "cut", evaluator=Recording(crash_after=2))  # 2 of generation 0's 4 stored
    manifest = tmp_path / "cut" / "e" / "manifest.json"
    m = json.loads(manifest.read_text())
    assert m["config"]["ppo_engine"] == engine  # stored with the run
    if engine == "sb3":  # an old run's manifest has no engine: it must resume with sb3, its engine
        del m["config"]["ppo_engine"]
        manifest.write_text(json.dumps(m))
    again = Recording()
    summary = resume_run("e", tmp_path / "cut", evaluator=again)
    assert summary.status == "completed" and summary.evals_used == 5
    assert again.engines == {engine} and again.trained[:2] == [2, 3]  # the rest of generation 0, regrouped
    got, want = rows(tmp_path / "cut", "e"), rows(tmp_path / "ref", "e")
    diff = sorted({k for a, b in zip(got, want) for k in a if not _same(a[k], b[k])})
    assert len(got) == len(want) and diff == [], diff
    assert all(r["status"] == "ok" for r in got if r["kind"] == "real")
    assert all(v["ok"] for v in verify_run("e", tmp_path / "cut"))  # aiea verify: every a* replays to its reward


def _same(a, b) -> bool:
    return np.array_equal(np.asarray(a, dtype=object), np.asarray(b, dtype=object)) if isinstance(a, list) else a == b


def test_stored_config_defaults_only_what_is_missing():
    base = RunConfig(task="Walker-v0", max_evals=30).model_dump(mode="json")
    old = {k: v for k, v in base.items() if k != "ppo_engine"}
    assert stored_config(old).ppo_engine == "sb3"
    assert stored_config({**base, "ppo_engine": "batched"}).ppo_engine == "batched"
    assert stored_config({**base, "ppo_engine": "batched"}).ppo_settings().engine == "batched"


def test_old_study_member_matches_an_sb3_study():
    from aiea_service.study.spec import config_differences, load_study

    spec = load_study("small", ppo_engine="sb3")
    member = spec.members()[0]
    old = {k: v for k, v in member.model_dump(mode="json").items() if k != "ppo_engine"}
    assert config_differences(old, member) == []
    assert config_differences(old, load_study("small", ppo_engine="batched").members()[0]) == ["ppo_engine"]


def test_groups_one_task_and_settings_in_order_and_default_sizes():
    from aiea_service.control.ppo import PPOSettings

    a, b = PPOSettings(updates=2, engine="batched"), PPOSettings(updates=3, engine="batched")
    body = np.ones((2, 2), np.int8)
    reqs = [RealRequest(i, "Walker-v0", body, i, a if i % 3 else b) for i in range(7)]
    groups = group_requests(reqs, 2)
    assert [[r.eval_id for r in g] for g in groups] == [[0, 3], [6], [1, 2], [4, 5]]
    assert default_group_size(reqs[:5], slots=1) == 5 and default_group_size(reqs[:5], slots=2) == 3
    assert default_group_size(reqs[:5], slots=9) == 1
    sb3 = [RealRequest(i, "Walker-v0", body, i, PPOSettings(updates=2, engine="sb3")) for i in range(5)]
    assert default_group_size(sb3, slots=1) == 1


@pytest.mark.slow  # real PPO until a timer cancels it
@pytest.mark.parametrize("engine", ENGINES)
def test_local_cancel_stops_a_group_at_its_next_checkpoint(engine):
    import threading
    import time

    from aiea_service.body import random_body
    from aiea_service.control.ppo import PPOSettings
    from aiea_service.evolution.evaluator import RunCancelled

    long = PPOSettings(updates=400, n_steps=16, eval_every=1, engine=engine)  # minutes for the whole group
    rng = np.random.default_rng(1)
    reqs = [RealRequest(i, "Walker-v0", random_body(rng), i, long) for i in range(2)]
    ev = LocalEvaluator(group_size=2)
    seen = []
    threading.Timer(2.0, ev.cancel.set).start()
    t0 = time.monotonic()
    with pytest.raises(RunCancelled, match="during a training group"):
        ev.evaluate(reqs, progress=seen.append)
    assert time.monotonic() - t0 < 60 and seen == []  # stopped inside the group, nothing reported
