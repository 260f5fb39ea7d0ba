"""The study report's accuracy section compares action inheritance and the RFEA forest on the SAME
candidates, with per-seed counts in both directions (issue 11, items 6 and 7)."""

from aiea_service.study.members import read_study
from aiea_service.study.report import write_report
from aiea_service.study.tables import surrogate_accuracy
from tests.study.test_stats import audit_rows, make_member, small_spec

TRUTH = [40, 30, 20, 10]
SEL = [True, True, False, False]


def test_accuracy_section_shows_both_surrogates_on_the_same_candidates(tmp_path):
    spec = small_spec(algorithms=("aiea", "rfea"), tasks=("Walker-v0",), seeds=(0, 1), audit=(1,))
    six = [1, 2, 3, 4, 5, 6]
    # seed 0: inheritance perfect, forest reversed; seed 1: inheritance reversed, forest perfect
    make_member(tmp_path, spec, "Walker-v0", "aiea", 0, six, extra=audit_rows([4, 3, 2, 1], TRUTH, SEL,
                                                                               rf=[1, 2, 3, 4]))
    make_member(tmp_path, spec, "Walker-v0", "aiea", 1, six, extra=audit_rows([1, 2, 3, 4], TRUTH, SEL[::-1],
                                                                               rf=[4, 3, 2, 1]))
    for s in spec.seeds:
        make_member(tmp_path, spec, "Walker-v0", "rfea", s, six, extra=audit_rows([4, 3, 2, 1], TRUTH, SEL))
    (a,) = surrogate_accuracy(read_study(spec, tmp_path))["per_task"]["Walker-v0"]["aiea"]
    assert a["tau_inheritance"] == [1.0, -1.0] and a["tau_rf"] == [-1.0, 1.0]
    assert a["rank_inheritance_mean"] == (1.5 + 3.5) / 2 and a["rank_rf_mean"] == (3.5 + 1.5) / 2
    md = write_report(spec, tmp_path, tmp_path / "out").read_text()
    assert "| task | algorithm | generation | seeds | candidates | tau: inheritance | tau: RF |" in md
    assert ("Walker-v0, AIEA's audited candidates: mean Kendall tau of action inheritance 0.00, of the RFEA "
            "forest on the same candidates 0.00; inheritance ranks better in 1 and the forest in 1 of 2") in md
    assert "RFEA: mean Kendall tau 1.00 over 2 (seed, generation) pair(s), on its own offspring" in md
    assert "not comparable with another algorithm's tau" in md
