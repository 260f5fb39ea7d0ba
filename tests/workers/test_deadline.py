"""workers.deadline: an overdue Ray task is cancelled and resubmitted, each key comes back once."""

import threading
import time

import numpy as np
import pytest

from workers.deadline import Deadlines


def _hang_once_fn(ray):
    @ray.remote(num_cpus=1, max_retries=0)
    def hang_once(marker: str, value):
        """First call (no marker yet): hangs, as a training on a cut-off node does. Later: returns at once."""
        import os

        if not os.path.exists(marker):
            open(marker, "w").close()
            time.sleep(600)
        return value

    return hang_once


def _drain(dl: Deadlines, timeout: float = 120) -> list:
    out, end = [], time.monotonic() + timeout
    while dl.pending and time.monotonic() < end:
        out += dl.wait(0.2)
    return out


@pytest.mark.slow  # a Ray session
def test_overdue_attempt_is_cancelled_and_resubmitted(ray_session, tmp_path):
    ray = ray_session
    fn = _hang_once_fn(ray)
    dl = Deadlines(factor=1.0, slack_s=8.0)
    dl.observe(1, 0.5)  # measured: 0.5 s per unit, so the deadline is 8.5 s (slack: a new worker process starts)
    dl.add("a", lambda: fn.remote(str(tmp_path / "m"), 42), units=1)
    got = _drain(dl)
    assert [k for k, _ in got] == ["a"]
    assert ray.get(got[0][1]) == 42
    assert dl.resubmits >= 1  # once, unless a worker start on a very busy machine took longer than the slack
    total = ray.cluster_resources()["CPU"]
    end = time.monotonic() + 30  # the hung attempt was force-cancelled: its CPU comes back
    while time.monotonic() < end and ray.available_resources().get("CPU", 0) < total:
        time.sleep(0.2)
    assert ray.available_resources().get("CPU", 0) == total


@pytest.mark.slow  # a Ray session
def test_no_deadline_before_anything_was_measured(ray_session, tmp_path):
    ray = ray_session

    @ray.remote(num_cpus=1)
    def slow(v):
        time.sleep(2.5)
        return v

    dl = Deadlines(factor=1.0, slack_s=0.1)
    dl.add(1, lambda: slow.remote(1))
    assert dl.deadline(1) is None  # no rate measured yet: no deadline
    got = _drain(dl)
    assert [ray.get(r) for _, r in got] == [1] and dl.resubmits == 0
    dl.observe(2, 1.0)
    dl.add(2, lambda: slow.remote(2), units=2)
    assert dl.deadline(2) == pytest.approx(dl._items[2].started + 1.0 * 2 * 0.5 + 0.1)
    dl.cancel_all()


def test_deadline_allows_for_items_queued_ahead():
    clock = [0.0]
    dl = Deadlines(factor=2.0, slack_s=10.0, slots=2, clock=lambda: clock[0])
    dl.observe(4, 8.0)  # 2 s per update
    for k in range(5):
        dl.add(k, lambda: object(), units=4)
    # 8 s expected x factor 2 per wave; items 0-1 in wave 1, 2-3 in wave 2, 4 in wave 3
    assert [dl.deadline(k) for k in range(5)] == [26.0, 26.0, 42.0, 42.0, 58.0]
    off = Deadlines(factor=0)
    off.observe(1, 1.0)
    off.add("x", lambda: object())
    assert off.deadline("x") is None  # factor 0: deadlines off (AIEA_DEADLINE_FACTOR=0)
    assert Deadlines.from_env({"AIEA_DEADLINE_FACTOR": "0"}).factor == 0


@pytest.mark.slow  # a Ray session
def test_evaluator_resubmits_a_hung_training_and_stores_it_once(ray_session, tiny_settings, monkeypatch, tmp_path):
    """RayEvaluator: a training whose first attempt never answers is resubmitted after its
    deadline; the run gets every result once (the real training's), none lost."""
    from aiea_service.body import random_body
    from aiea_service.evolution.evaluator import RealRequest
    from workers import ppo_task
    from workers.evaluator import RayEvaluator

    ray = ray_session
    hang = _hang_once_fn(ray)
    real_submit = ppo_task.submit_group

    def submit_group(group, **kw):  # the evaluator submits group tasks (one body each here)
        if any(r.eval_id == 1 for r in group) and not (tmp_path / "m").exists():
            return hang.remote(str(tmp_path / "m"), None)  # attempt 1 of eval 1: a node that went silent
        return real_submit(group, **kw)

    monkeypatch.setattr(ppo_task, "submit_group", submit_group)
    rng = np.random.default_rng(3)
    reqs = [RealRequest(i, "Walker-v0", random_body(rng), i, tiny_settings) for i in range(2)]
    ev = RayEvaluator(pool_size=1, group_size=1)
    ev.deadlines = Deadlines(factor=1.0, slack_s=10.0)
    ev.deadlines.observe(1, 1.0)  # as if an earlier generation had measured 1 s per update
    seen, box = [], {}
    th = threading.Thread(target=lambda: box.setdefault("out", ev.evaluate(reqs, progress=seen.append)), daemon=True)
    th.start()
    th.join(120)
    ev.close()
    assert not th.is_alive(), "evaluate hung on the silent attempt"
    assert sorted(r.eval_id for r in seen) == [0, 1]
    assert [r.status for r in box["out"]] == ["ok", "ok"]
    assert ev.stats["deadline_resubmits"] >= 1


@pytest.mark.parametrize("private, env, factor", [(True, None, 0.0), (False, None, 3.0), (True, "2", 2.0)])
def test_private_instance_has_no_deadlines_unless_asked(monkeypatch, private, env, factor):
    """A private local instance is this machine alone: a slow training there is a busy machine, not a
    cut link, and resubmitting it throws its work away. A cluster keeps its deadlines; so does an
    explicit AIEA_DEADLINE_FACTOR."""
    from workers import cluster
    from workers.evaluator import RayEvaluator

    if env is None:
        monkeypatch.delenv("AIEA_DEADLINE_FACTOR", raising=False)
    else:
        monkeypatch.setenv("AIEA_DEADLINE_FACTOR", env)
    monkeypatch.setattr(cluster, "connect", lambda **kw: cluster.RayConnection(
        "local" if private else "existing", started=private, private=private))
    ev = RayEvaluator(pool_size=1)
    ev.connect()
    assert ev.deadlines.factor == factor
