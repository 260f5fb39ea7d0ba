"""Issue 31, item 7: a study file built on a preset gets no notes quoting the preset's numbers
when it changes them (the report's Notes line then contradicted its Settings table)."""

from aiea_service.study.report import _header
from aiea_service.study.spec import PRESETS, load_study
from aiea_service.study.tables import settings


def test_changed_preset_drops_its_numbers_from_the_notes(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("preset: small\nname: mine\nseeds: [0, 1, 2, 3, 4, 5]\nmax_evals: 40\n")
    spec = load_study(f)
    assert "3 seeds" in PRESETS["small"]["notes"] and "3 seeds" not in spec.notes
    assert spec.notes.startswith("preset small with max_evals, seeds changed by the study file")
    st = {"settings": settings(spec), "members": {"code_versions": [], "total": 0, "completed": [],
                                                  "not_completed": [], "missing": [], "skipped": {}}}
    text = "\n".join(_header(st, "now"))
    assert "| seeds | 0-5 |" in text and "24 real evaluations" not in text and "3 seeds (paper 5)" not in text


def test_unchanged_preset_or_own_notes_are_kept(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("preset: small\nname: renamed\nconcurrent: 1\nseeds: [0, 1, 2]\n")  # same numbers as the preset
    assert load_study(f).notes == PRESETS["small"]["notes"]
    f.write_text("preset: small\nseeds: [0]\nnotes: one seed, a smoke test\n")
    assert load_study(f).notes == "one seed, a smoke test"
