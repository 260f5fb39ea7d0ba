"""The training broker: concurrent members' trainings in shared batches, each member's results its own."""

import threading
import time

import numpy as np
import pytest

from aiea_service.control.ppo import PPOSettings
from aiea_service.evolution.evaluator import LocalEvaluator, RealRequest, RealResult, RunCancelled
from aiea_service.study.broker import TrainingBroker


def member_requests(first_body: int, n: int, settings) -> list[RealRequest]:
    from aiea_service.body import random_body

    rng = np.random.default_rng(first_body)
    return [RealRequest(i, "Walker-v0", random_body(rng), 100 * first_body + i, settings) for i in range(n)]


def run_members(broker, calls):
    """Each (requests) evaluated by its own member in its own thread, at once; results and progress."""
    out, seen, errors = {}, {}, {}
    members = [broker.member() for _ in calls]

    def go(i):
        seen[i] = []
        try:
            out[i] = members[i].evaluate(calls[i], progress=lambda r, i=i: seen[i].append((r.eval_id, threading.get_ident(), r.fitness)))
        except BaseException as exc:  # noqa: BLE001 - reported to the test
            errors[i] = exc
        finally:
            members[i].close()
        seen[i] = [(e, t == threading.get_ident(), f) for e, t, f in seen[i]]

    threads = [threading.Thread(target=go, args=(i,)) for i in range(len(calls))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    return out, seen, errors


@pytest.mark.slow  # real PPO: members trained brokered and alone (13 CPU s)
def test_brokered_members_get_their_unbrokered_results():
    settings = PPOSettings(updates=2, n_steps=16, eval_every=2, engine="batched")
    a, b = member_requests(1, 2, settings), member_requests(2, 3, settings)  # eval ids 0, 1 and 0, 1, 2 overlap
    broker = TrainingBroker(LocalEvaluator(), window_s=30.0, exclusive=True)
    try:
        out, seen, errors = run_members(broker, [a, b])
    finally:
        broker.close()
    assert not errors
    assert broker.batches == [[2, 3]] or broker.batches == [[3, 2]]  # one shared batch, no 30 s wait
    for i, reqs in enumerate([a, b]):
        alone = LocalEvaluator().evaluate(reqs)
        got = out[i]
        assert [r.eval_id for r in got] == [r.eval_id for r in reqs] and all(r.status == "ok" for r in got)
        assert [r.fitness for r in got] == [r.fitness for r in alone]
        assert all(np.array_equal(x.actions, y.actions) for x, y in zip(got, alone))
        assert all(x.policy and x.env_steps == y.env_steps for x, y in zip(got, alone))  # (zips hold timestamps)
        # progress: once per result, the member's own ids, in the member's own thread
        assert sorted(e for e, _, _ in seen[i]) == [r.eval_id for r in reqs] and all(t for _, t, _ in seen[i])
    assert got[0].timings["group_size"] == 5  # trained as one group of both members' bodies


class GatedEvaluator:
    """A fake inner evaluator (isolates the broker): waits for ``gate``, then returns fitness = seed."""

    def __init__(self, fail: bool = False):
        self.gate, self.calls, self.fail = threading.Event(), [], fail

    def evaluate(self, requests, progress=None):
        self.calls.append([r.eval_id for r in requests])
        self.gate.wait(30)
        if self.fail:
            raise ConnectionError("the cluster went away")
        out = [RealResult(r.eval_id, "ok", float(r.seed)) for r in requests]
        for r in out:
            progress(r)
            progress(r)  # a retried report: still delivered once
        return out


def fake_requests(seeds):
    return [RealRequest(i, "Walker-v0", np.ones((2, 2)), s, None) for i, s in enumerate(seeds)]


def test_a_cancelled_member_stops_at_once_and_the_batch_goes_on():
    inner = GatedEvaluator()
    broker = TrainingBroker(inner, window_s=30.0)
    m1, m2 = broker.member(), broker.member()
    res, err = {}, {}
    t2 = threading.Thread(target=lambda: res.setdefault(2, m2.evaluate(fake_requests([7, 8]))))

    def one():
        try:
            m1.evaluate(fake_requests([5]))
        except RunCancelled as exc:
            err[1] = exc

    t1 = threading.Thread(target=one)
    t1.start(), t2.start()
    while not inner.calls:
        time.sleep(0.01)
    m1.cancel.set()
    t1.join(5)
    assert not t1.is_alive() and isinstance(err[1], RunCancelled)  # while the batch still trains
    inner.gate.set()
    t2.join(5)
    broker.close()
    assert inner.calls == [[0, 1, 2]] and [(r.eval_id, r.fitness) for r in res[2]] == [(0, 7.0), (1, 8.0)]


def test_a_lone_member_waits_only_the_window_and_errors_reach_every_member():
    inner = GatedEvaluator(fail=True)
    inner.gate.set()
    broker = TrainingBroker(inner, window_s=0.2)
    m1, m2 = broker.member(), broker.member()  # two open members, one asks: dispatched after the window
    t0 = time.monotonic()
    with pytest.raises(ConnectionError):
        m1.evaluate(fake_requests([1]))
    assert time.monotonic() - t0 < 5 and inner.calls == [[0]]
    m1.close(), m2.close()
    broker.close()
    with pytest.raises(RuntimeError):
        broker.member()


@pytest.mark.slow  # two tiny studies in-process (~10 s on a quiet machine, ~30 s loaded)
def test_study_run_with_the_broker_stores_the_same_results(tmp_path, capsys):
    import pyarrow.dataset as ds

    from aiea_service.cli import main

    f = tmp_path / "s.yaml"
    f.write_text("name: b\ntasks: [Walker-v0]\nalgorithms: [aiea, ga]\nseeds: [0]\npop_size: 2\nmax_evals: 3\n"
                 "ppo_updates: 1\nppo_steps: 16\neval_every: 1\nconcurrent: 2\n")

    def rewards(archive):
        out = {}
        for run in sorted((archive).iterdir()):
            t = ds.dataset(run / "evaluations").to_table(columns=["kind", "eval_id", "real_reward"]).to_pylist()
            out[run.name] = sorted((r["eval_id"], r["real_reward"]) for r in t if r["kind"] == "real")
        return out

    # plain: one member at a time (--local trains in each member's thread; two at once can trip Taichi's
    # one-thread rule); brokered: both at once, every training on the broker's one thread
    for name, flags in (("plain", ["--concurrent", "1"]), ("brokered", ["--broker"])):
        assert main(["study", "run", str(f), "--archive", str(tmp_path / name), "--local", *flags,
                     "--update-cost", "0.01,0.01"]) == 0
    assert "training broker:" in capsys.readouterr().err
    plain, brokered = rewards(tmp_path / "plain"), rewards(tmp_path / "brokered")
    assert len(plain) == 2 and all(len(v) == 3 for v in plain.values()) and brokered == plain
