"""The report's claim statistics on a real (tiny, hand-made) archive: per-seed finals, the target
stated as GA's median final, evaluations and CPU to the target per seed with censoring, and the
tests, matching the pure functions on the same numbers."""

import numpy as np
import pytest
from scipy import stats

from aiea_service.study.claim import claim_table, cpu_paid
from aiea_service.study.members import read_study
from aiea_service.study.survival import kaplan_meier, log_rank

from .test_stats import audit_rows, make_member, small_spec


def test_claim_table_from_an_archive(tmp_path):
    spec = small_spec(tasks=("Walker-v0",), algorithms=("aiea", "ga"), seeds=(0, 1, 2, 3), max_evals=4)
    aiea = {0: [1, 3, 5, 6], 1: [2, 4, 4, 4], 2: [1, 1, 7, 7], 3: [0, 2, 2, 3]}
    ga = {0: [1, 2, 2, 4], 1: [1, 1, 3, 3], 2: [2, 2, 5, 5], 3: [0, 1, 1, 2]}
    for s in spec.seeds:  # AIEA members pay 2 CPU s per training and scoring in generation 1
        make_member(tmp_path, spec, "Walker-v0", "aiea", s, aiea[s], cpu=2.0,
                    extra=audit_rows([1, 2], [1, 2], [True, False], generation=1))
        make_member(tmp_path, spec, "Walker-v0", "ga", s, ga[s], cpu=1.0)
    data = read_study(spec, tmp_path)
    c = claim_table(spec, data)["Walker-v0"]
    assert c["finals"] == {"aiea": {0: 6, 1: 4, 2: 7, 3: 3}, "ga": {0: 4, 1: 3, 2: 5, 3: 2}}
    assert c["target"] == 3.5 and "median final of ga over its 4 seed(s)" in c["target_rule"]
    ev = c["evaluations"]
    # AIEA reaches 3.5 at evaluation 3, 2, 3 and never (censored at 4); GA at 4, never, 3, never
    assert {s: (v["time"], v["reached"]) for s, v in ev["aiea"]["per_seed"].items()} == {
        0: (3.0, True), 1: (2.0, True), 2: (3.0, True), 3: (4.0, False)}
    assert {s: (v["time"], v["reached"]) for s, v in ev["ga"]["per_seed"].items()} == {
        0: (4.0, True), 1: (4.0, False), 2: (3.0, True), 3: (4.0, False)}
    assert ev["aiea"]["kaplan_meier"]["median"] == 3.0 and ev["ga"]["kaplan_meier"]["median"] == 4.0  # S: 0.75, 0.5
    vs = c["versus"]["ga"]
    lr = log_rank([3, 2, 3, 4], [True, True, True, False], [4, 4, 3, 4], [True, False, True, False])
    assert vs["log_rank_evaluations"]["p"] == pytest.approx(lr.p)
    assert vs["rank_sum"]["p"] == pytest.approx(stats.mannwhitneyu([6, 4, 7, 3], [4, 3, 5, 2]).pvalue)
    assert vs["signed_rank"]["p"] == pytest.approx(0.125)  # 4 of 4 seeds higher: 2 * 2^-4
    assert vs["mean_paired_difference"]["estimate"] == 1.5
    # CPU actually paid: trainings in order (2 + 0.2 each for AIEA) plus generation 1's scoring
    # (two surrogate rows of 0.5 + 0.25) from the first generation-1 evaluation on (eval ids 2, 3)
    m = next(m for m in data.members if m.algorithm == "aiea" and m.seed == 0)
    assert cpu_paid(m) == pytest.approx([2.2, 4.4, 6.6 + 1.5, 8.8 + 1.5])
    assert c["cpu_s"]["aiea"]["per_seed"][0] == {"time": pytest.approx(8.1), "reached": True}
    km = kaplan_meier([8.1, 4.4, 8.1, 10.3], [True, True, True, False])
    assert c["cpu_s"]["aiea"]["kaplan_meier"]["survival"] == pytest.approx(km.survival)
    assert np.isclose(c["cpu_s"]["ga"]["per_seed"][0]["time"], 4 * 1.1)
