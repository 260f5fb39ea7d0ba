"""Study files, presets, members; running a study, interrupting it and running it again."""

import threading
import time

import pytest

from aiea_service.archive import RunReader, list_runs
from aiea_service.evolution.evaluator import LocalEvaluator
from aiea_service.study.runner import StudyConfigMismatch, estimate_cpu_hours, run_study, study_status
from aiea_service.study.spec import PRESETS, StudySpec, load_study, member_id
from workers.manager import RunManager

TINY = dict(name="t", tasks=("Walker-v0",), algorithms=("aiea", "ga"), seeds=(0, 1), pop_size=2, max_evals=3,
            ppo_updates=1, ppo_steps=16, eval_every=1, concurrent=1)


def test_presets_load_and_paper_has_the_papers_settings():
    paper = load_study("paper")
    assert len(paper.tasks) == 31 and "Traverser-v0" not in paper.tasks
    assert paper.pop_size == 20 and paper.seeds == (0, 1, 2, 3, 4) and paper.max_evals is None
    budgets = {c.task: c.budget() for c in paper.members()}
    assert set(budgets.values()) == {100, 150, 200}
    assert all(c.updates() == c.ppo_settings().updates for c in paper.members()[:5])
    small = load_study("small")
    assert {"Walker-v0", "Carrier-v0"} <= set(small.tasks) and {"aiea", "ga", "rfea"} <= set(small.algorithms)
    assert len(small.seeds) >= 3
    assert set(PRESETS) == {"paper", "small", "walker6", "paper-walker", "paper-walker16"}


def test_study_file_yaml_and_json(tmp_path):
    y = tmp_path / "s.yaml"
    y.write_text("preset: small\nname: mine\nseeds: [4]\n")
    s = load_study(y)
    assert s.name == "mine" and s.seeds == (4,) and s.tasks == PRESETS["small"]["tasks"]
    assert s.members()[0].run_id == member_id("mine", s.tasks[0], s.algorithms[0], 4)
    j = tmp_path / "s.json"
    j.write_text('{"name": "j", "tasks": ["Walker-v0"], "algorithms": ["ga"], "seeds": [0, 0, 1]}')
    assert load_study(j).seeds == (0, 1)


@pytest.mark.parametrize("bad, words", [
    (dict(TINY, tasks=("Nope-v0",)), "Nope-v0"),
    (dict(TINY, algorithms=("sgd",)), "algorithms"),
    (dict(TINY, max_evals=1), "pop_size"),
    (dict(TINY, name="../x"), "study name"),
    (dict(TINY, seeds=(-1,)), "seeds"),
])
def test_bad_study_is_refused_with_the_reason(bad, words):
    with pytest.raises(ValueError, match=words.replace(".", r"\.")):
        StudySpec(**bad)


def test_missing_file_and_unknown_preset(tmp_path):
    with pytest.raises(FileNotFoundError, match="no study file"):
        load_study(tmp_path / "none.yaml")
    f = tmp_path / "p.yaml"
    f.write_text("preset: huge\n")
    with pytest.raises(ValueError, match="unknown preset"):
        load_study(f)


def test_audits_only_for_algorithms_with_a_surrogate():
    s = StudySpec(**dict(TINY, algorithms=("aiea", "ga", "rfea"), audit=(1,)))
    by_alg = {c.algorithm: c.audit for c in s.members()}
    assert by_alg == {"aiea": (1,), "ga": (), "rfea": (1,)}


def test_estimate_counts_trainings():
    s = StudySpec(**dict(TINY, audit=(1,)))
    est = estimate_cpu_hours(s, seconds_per_update=0.1, overhead_s=2.0)
    # 2 seeds x (2 algorithms x 3 evaluations + 1 audited generation x 2N candidates for aiea only)
    assert est["trainings"] == 2 * (2 * 3 + 1 * 2 * 2)
    # each: 1 update + one evaluation episode of 500 steps (priced per step like an update of 16 steps) + 2 s
    assert est["cpu_hours"] == pytest.approx(est["trainings"] * (0.1 * (1 + 500 / 16) + 2.0) / 3600)


class CountingEvaluator(LocalEvaluator):
    """The real local evaluator, counting every training it starts."""

    trained = []
    lock = threading.Lock()

    def evaluate(self, requests, progress=None):
        def count(result):
            with self.lock:
                CountingEvaluator.trained.append(result.eval_id)
            if progress:
                progress(result)

        return super().evaluate(requests, progress=count)


@pytest.mark.slow  # real PPO: a study interrupted and resumed (12 CPU s)
def test_interrupted_study_resumes_without_running_any_member_twice(tmp_path):
    spec = StudySpec(**TINY)
    CountingEvaluator.trained = []
    manager = RunManager(tmp_path, evaluator_factory=lambda m: CountingEvaluator(), max_concurrent=1)
    done = []
    t = threading.Thread(target=lambda: done.append(run_study(spec, tmp_path, manager, poll_s=0.2)), daemon=True)
    t.start()
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:  # interrupt once the first member is done and the second has begun
        st = {s.run_id: s for s in study_status(spec, tmp_path)}
        if sum(s.status == "completed" for s in st.values()) >= 1 and any(
                s.status == "running" and s.evals_used >= 1 for s in st.values()):
            break
        time.sleep(0.1)
    manager.close(cancel=True, timeout=120)
    t.join(120)
    first = {s.run_id: s.status for s in study_status(spec, tmp_path)}
    assert "completed" in first.values() and set(first.values()) != {"completed"}
    trained_first = len(CountingEvaluator.trained)

    manager2 = RunManager(tmp_path, evaluator_factory=lambda m: CountingEvaluator(), max_concurrent=1)
    try:
        final = run_study(spec, tmp_path, manager2, poll_s=0.2)
    finally:
        manager2.close()
    assert [s.status for s in final] == ["completed"] * len(spec.members())
    # every member's budget trained exactly once over both passes: nothing redone, nothing skipped
    assert len(CountingEvaluator.trained) == sum(c.budget() for c in spec.members())
    assert len(CountingEvaluator.trained) > trained_first
    for c in spec.members():
        r = RunReader(c.run_id, tmp_path)
        assert r.check() == [] and sorted(r.eval_ids()) == list(range(c.budget()))
    # a third pass finds nothing to do
    n = len(CountingEvaluator.trained)
    manager3 = RunManager(tmp_path, evaluator_factory=lambda m: CountingEvaluator(), max_concurrent=1)
    try:
        run_study(spec, tmp_path, manager3, poll_s=0.2)
    finally:
        manager3.close()
    assert len(CountingEvaluator.trained) == n
    assert {i.run_id for i in list_runs(tmp_path)} == {c.run_id for c in spec.members()}


def test_changed_study_is_refused(tmp_path):
    from aiea_service.runs import create_run

    spec = StudySpec(**TINY)
    cfg = spec.members()[0]
    create_run(cfg.model_copy(update={"max_evals": 4}), tmp_path).close()
    with pytest.raises(StudyConfigMismatch, match="another config"):
        study_status(spec, tmp_path)
