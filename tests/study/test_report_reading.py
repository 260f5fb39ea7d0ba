"""The report's generated sentences state both directions per seed, name a direction that holds on
every seed, and say what a target mean stands on (issue 11, item 7)."""

from aiea_service.study.report import write_report
from tests.study.test_stats import make_member, small_spec


def test_sentences_report_both_directions_and_the_targets_seeds(tmp_path):
    spec = small_spec(algorithms=("aiea", "aiea-noe", "ga"), tasks=("Carrier-v0",), baseline="aiea", target="ga")
    finals = {"aiea": [0.069, 0.101, 0.097], "aiea-noe": [0.095, 0.671, 0.115], "ga": [-0.003, -0.003, 0.113]}
    for a, fs in finals.items():
        for s, f in enumerate(fs):
            make_member(tmp_path, spec, "Carrier-v0", a, s, [f - 1, f - 0.5, f - 0.2, f - 0.3, f, f - 0.1])
    md = write_report(spec, tmp_path, tmp_path / "out").read_text()
    # the mean comparison alone hides that AIEA-noE wins on every seed
    assert ("Per seed, AIEA's final against AIEA-noE's: Carrier-v0 0 higher, 3 lower, 0 tied; consistent: "
            "AIEA-noE beats AIEA on all 3 seeds of Carrier-v0 (0.095 vs 0.069, 0.671 vs 0.101, 0.115 vs 0.097).") in md
    assert "Per seed, AIEA's final against GA's: Carrier-v0 2 higher, 1 lower, 0 tied." in md
    # GA's target is one seed's result
    assert ("Carrier-v0: GA's final mean 0.036 (the target below) is the mean of its seeds' finals "
            "-0.003, -0.003, 0.113; 1 of 3 seed(s) reach it.") in md
    assert "wall-clock: the whole run, audits and waiting for a shared CPU included" in md
