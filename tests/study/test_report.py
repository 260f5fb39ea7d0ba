"""The study report: report.md with valid PNGs and relative links, report.html rendering the same page,
report.json equal to the statistics."""

from __future__ import annotations

import json
import re
from html import escape

import pytest
from PIL import Image

from aiea_service.archive import RunWriter
from aiea_service.study.members import study_curves
from aiea_service.study.report import write_report
from aiea_service.study.tables import final_table, wilcoxon_table
from tests.study.test_markdown_html import Tree
from tests.study.test_stats import audit_rows, grid_rewards, make_member, make_study, real_rows, small_spec


@pytest.fixture
def full_study(tmp_path):
    spec = small_spec(algorithms=("aiea", "ga", "rfea"), audit=(1,))
    rewards = grid_rewards(spec, {"aiea": 10, "ga": 5, "rfea": 7})
    perfect = audit_rows([4, 3, 2, 1], [40, 30, 20, 10], [True, True, False, False])
    extra = {(t, "aiea", s): perfect for t in spec.tasks for s in spec.seeds}
    root = tmp_path / "archive"
    make_study(root, spec, rewards, extra=extra)
    return spec, root


def _links(md: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)


def _md_tables(md: str) -> list[list[list[str]]]:
    """The pipe tables of report.md as rows of cell text, Markdown marks (**, `, \\|) removed."""
    tables, lines = [], md.split("\n")
    for i, line in enumerate(lines):
        if line.startswith("|---") and i and lines[i - 1].startswith("|"):
            rows, j = [lines[i - 1]], i + 1
            while j < len(lines) and lines[j].startswith("|"):
                rows.append(lines[j])
                j += 1
            tables.append([[re.sub(r"\*\*|`", "", c.strip()).replace("\\|", "|")
                            for c in re.split(r"(?<!\\)\|", r.strip()[1:-1])] for r in rows])
    return tables


def assert_html_matches(out, md: str) -> None:
    """report.html beside report.md: every table of the .md as a <table> with the same cells, every figure
    an <img> whose src is a file beside the page, no script and nothing loaded from elsewhere."""
    page = (out / "report.html").read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and "<script" not in page and "<link" not in page
    tree = Tree(page)
    md_tables = _md_tables(md)
    assert md_tables and tree.tables == md_tables
    assert page.count("<table>") == len(md_tables)
    srcs = [im["src"] for im in tree.images]
    assert srcs == _links(md)
    for src in srcs:
        assert "/" not in src and ":" not in src and (out / src).is_file()
    assert "<h1" in page and page.count("<h2") == md.count("\n## ")


def test_report_files_figures_and_json(full_study, tmp_path):
    spec, root = full_study
    out = tmp_path / "report"
    md_path = write_report(spec, root, out)
    md = md_path.read_text()
    assert md_path == out / "report.md"
    links = _links(md)
    assert {"curves-Walker-v0.png", "curves-Carrier-v0.png", "cost.png", "accuracy-Walker-v0.png"} <= set(links)
    for name in links:
        assert "/" not in name  # relative, beside the page
        with Image.open(out / name) as im:
            im.verify()
            assert im.format == "PNG"
    doc = json.loads((out / "report.json").read_text())
    assert sorted(doc["figures"]) == sorted(links)
    assert_html_matches(out, md)
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "<title>Study t</title>" in page
    assert all(f"<li>{escape(s, quote=False)}</li>" in page for s in doc["summary"])

    curves = study_curves(spec, root)
    ft = final_table(spec, curves)
    for (t, a), cell in ft["cells"].items():
        assert doc["finals"]["cells"][f"{t}|{a}"]["mean"] == pytest.approx(cell.mean)
        assert doc["finals"]["cells"][f"{t}|{a}"]["std"] == pytest.approx(cell.std)
    assert doc["finals"]["average_rank"] == {"aiea": 1.0, "ga": 3.0, "rfea": 2.0} == ft["average_rank"]
    w = wilcoxon_table(spec, curves)
    for (t, a), res in w["per_task"].items():
        assert doc["wilcoxon"]["per_task"][f"{t}|{a}"]["p"] == pytest.approx(res.p)
    assert doc["wilcoxon"]["pooled"]["ga"]["p"] == pytest.approx(0.03125)

    # the numbers appear in the page, best bolded, and the factual sentences say what the tests can show
    aiea_walker = doc["finals"]["cells"]["Walker-v0|aiea"]
    assert f"**{aiea_walker['mean']:.3f} ({aiea_walker['std']:.3f})**" in md
    assert "AIEA's mean final best is higher than GA's on 2 of 2 tasks" in md
    assert "smallest attainable p is 0.25, so no per-task difference can be significant" in md
    assert "tiny test study" in md and "test 1.0" in md and "3 of 3" not in md
    assert "6 of 6 tasks" not in md and "18 of 18 members completed" in md
    assert doc["summary"] and all(s in md for s in doc["summary"])
    tau = doc["accuracy"]["per_task"]["Walker-v0"]["aiea"][0]
    assert tau["tau_mean"] == 1.0 and tau["survivor_rank_mean"] == 1.5
    assert "No accuracy for GA, RFEA" in md
    assert doc["evaluations_to_target"]["Walker-v0"]["evaluations"]["ga"] == 5  # ga's mean curve: 5.1 at 5


def test_partial_study_lists_missing_and_running(tmp_path):
    spec = small_spec()
    rewards = grid_rewards(spec, {"aiea": 10, "ga": 5})
    rewards[("Carrier-v0", "ga", 0)] = [3.0, None]
    make_study(tmp_path / "a", spec, rewards, skip={("Walker-v0", "ga", 2), ("Carrier-v0", "aiea", 1)},
               running={("Carrier-v0", "ga", 0)})
    md = write_report(spec, tmp_path / "a", tmp_path / "r").read_text()
    doc = json.loads((tmp_path / "r" / "report.json").read_text())
    assert doc["members"]["missing"] == ["t--walker-v0--ga--s2", "t--carrier-v0--aiea--s1"]
    assert "`t--walker-v0--ga--s2`" in md and "`t--carrier-v0--aiea--s1`" in md
    assert "9 of 12 members completed, 1 interrupted, 2 missing" in md  # its writer is gone: interrupted
    assert "| `t--carrier-v0--ga--s0` | interrupted | 2 / 6 |" in md
    assert doc["finals"]["cells"]["Carrier-v0|ga"]["incomplete"] is True
    assert "Cells marked * include unfinished members" in md
    assert "No member has audit rows" in md
    for name in _links(md):
        with Image.open(tmp_path / "r" / name) as im:
            im.verify()
    assert_html_matches(tmp_path / "r", md)
    assert "<td><code>t--carrier-v0--ga--s0</code></td><td>interrupted</td><td>2 / 6</td>" in \
        (tmp_path / "r" / "report.html").read_text(encoding="utf-8")


def test_empty_study_still_writes(tmp_path):
    spec = small_spec(tasks=("Walker-v0",), seeds=(0,))
    make_member(tmp_path / "a", spec, "Walker-v0", "aiea", 0, [], status="running")
    md = write_report(spec, tmp_path / "a", tmp_path / "r").read_text()
    assert "0 of 2 members completed" in md and "1 missing" in md
    json.loads((tmp_path / "r" / "report.json").read_text())
    assert_html_matches(tmp_path / "r", md)


def test_live_member_and_missing_baseline(tmp_path):
    spec = small_spec(algorithms=("ga", "rfea"), tasks=("Walker-v0",), seeds=(0,))  # baseline aiea not run
    make_member(tmp_path / "a", spec, "Walker-v0", "ga", 0, [1, 2, 3, 4, 5, 6])
    cfg = spec.config("Walker-v0", "rfea", 0)
    with RunWriter.create(cfg.run_id, cfg.model_dump(), root=tmp_path / "a", version="test 1.0",
                          heartbeat_thread=False) as w:  # its writer is alive while the report is made
        w.set_status("running")
        w.write_evaluations(real_rows([2.0, 7.0]))
        md = write_report(spec, tmp_path / "a", tmp_path / "r").read_text()
    assert "| `t--walker-v0--rfea--s0` | running | 2 / 6 |" in md
    assert "The baseline AIEA is not among the study's algorithms" in md
    doc = json.loads((tmp_path / "r" / "report.json").read_text())
    assert doc["evaluations_to_target"]["Walker-v0"]["evaluations"] == {"ga": 6, "rfea": 2}
