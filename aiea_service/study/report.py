"""A study's report: ``report.md`` with PNG figures beside it, ``report.html`` (the same page for a browser:
self-contained, inline CSS, no script) and ``report.json`` with every number.

Everything shown comes from :func:`.tables.study_stats` (the dict written as ``report.json``), so
the page, the JSON and the dashboard cannot disagree. The "Summary" section is generated from
those numbers as plain factual sentences (counts, comparisons, what a test can and cannot show);
it draws no conclusions of its own. Figures are drawn with matplotlib's object API on the Agg
canvas (no pyplot, no display, no global backend switch).
"""

from __future__ import annotations

import json
import re
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..evolution.registry import ALGORITHMS, FOREST
from .markdown_html import html_page
from .spec import StudySpec
from .stats import ALPHA, SIGNS, WILCOXON_METHODS, min_attainable_p
from .tables import study_stats

PHASES = (("ppo_cpu_s", "PPO"), ("record_cpu_s", "a* recording"), ("surrogate_cpu_s", "surrogate"),
          ("error_cpu_s", "error estimation"))


# The registry is read when a report is written (an algorithm registered later has its label and
# colour); a member of an algorithm no longer registered keeps its name and matplotlib's colour.
def _n(a: str) -> str:
    """The algorithm's label (aiea -> AIEA, aiea-noe -> AIEA-noE, ...)."""
    return ALGORITHMS[a].label if a in ALGORITHMS else a


def _colour(a: str) -> str | None:
    """The algorithm's colour, the dashboard's (None: matplotlib's next)."""
    return ALGORITHMS[a].colour if a in ALGORITHMS else None


def _forest_scored(a: str) -> bool:
    """The member's own score is the RFEA forest, over its own offspring (not AIEA's candidates)."""
    return a in ALGORITHMS and ALGORITHMS[a].audit_scores == FOREST


def _f(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _p(x: float | None) -> str:
    return "—" if x is None else f"{x:.4g}"


def _dur(s: float | None) -> str:
    """Seconds in the unit a reader takes in at a glance."""
    if s is None:
        return "—"
    if s < 100:
        return f"{s:.1f} s"
    if s < 6000:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.2f} h"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    def row(cells: list[str]) -> str:  # a pipe inside a cell (a name, a note) must not split it
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    out = [row(header), "|" + "---|" * len(header)]
    out += [row(r) for r in rows]
    return out + [""]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)


# --------------------------------------------------------------------------- figures


def _curve_figure(task: str, st: dict, path: Path) -> None:
    """Best-so-far mean and 95 % band per algorithm over real evaluations (Figs. 7-9)."""
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.subplots()
    for a, band in st["curves"][task].items():
        m = np.array(band["mean"], dtype=float)
        lo, hi = np.array(band["low"], dtype=float), np.array(band["high"], dtype=float)
        x = np.arange(1, len(m) + 1)
        late = len(band["incomplete_seeds"])
        (line,) = ax.plot(x, m, color=_colour(a),
                          label=f"{_n(a)} (n={len(band['seeds'])}" + (f", {late} unfinished)" if late else ")"))
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.set_xlabel("real evaluations")
    ax.set_ylabel("best reward so far")
    ax.set_title(f"{task}: mean and 95 % t-interval over seeds")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize="small")
    fig.savefig(path, dpi=110)


def _accuracy_figure(task: str, per_alg: dict[str, list[dict]], path: Path) -> None:
    """Kendall tau and survivors' mean true rank per audited generation (Figs. 6 and 13): each
    member's own surrogate solid, the RFEA forest on the same (AIEA) candidates dashed."""
    fig = Figure(figsize=(9.0, 3.6), layout="constrained")
    ax_tau, ax_rank = fig.subplots(1, 2)

    def nan(v):
        return np.nan if v is None else v

    for a, gens in per_alg.items():
        g = [e["generation"] for e in gens]
        tau = [nan(e["tau_mean"]) for e in gens]
        rank = [nan(e["survivor_rank_mean"]) for e in gens]
        (line,) = ax_tau.plot(g, tau, marker="o", color=_colour(a), label=_n(a))
        for e in gens:  # each seed, faint
            ax_tau.scatter([e["generation"]] * len(e["tau"]), [nan(v) for v in e["tau"]],
                           color=line.get_color(), alpha=0.3, s=12)
        ax_rank.plot(g, rank, marker="o", color=line.get_color(), label=_n(a))
        if not _forest_scored(a) and any(e.get("tau_rf_mean") is not None for e in gens):
            label = f"RF on {_n(a)}'s candidates"
            ax_tau.plot(g, [nan(e.get("tau_rf_mean")) for e in gens], marker="s", linestyle="--",
                        color=line.get_color(), label=label)
            ax_rank.plot(g, [nan(e.get("rank_rf_mean")) for e in gens], marker="s", linestyle="--",
                         color=line.get_color(), label=label)
    ax_tau.set_ylim(-1.05, 1.05)
    ax_tau.axhline(0, color="grey", linewidth=0.5)
    ax_tau.set_xlabel("generation")
    ax_tau.set_ylabel("Kendall tau (score vs audited reward)")
    ax_rank.set_xlabel("generation")
    ax_rank.set_ylabel("survivors' mean true rank (1 = best)")
    for ax in (ax_tau, ax_rank):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle(f"{task}: surrogate accuracy on audited generations")
    fig.savefig(path, dpi=110)


def _cost_figure(st: dict, path: Path) -> bool:
    """Mean CPU per completed run by phase, audit apart (hatched); False when no run has completed."""
    per_alg = {a: c["mean_per_run"] for a, c in st["cost"]["per_algorithm"].items() if c["mean_per_run"]}
    if not per_alg:
        return False
    fig = Figure(figsize=(6.4, 0.6 * len(per_alg) + 1.6), layout="constrained")
    ax = fig.subplots()
    names = [_n(a) for a in per_alg]
    top = max(c["cpu_s"] + c["audit_cpu_s"] for c in per_alg.values())
    unit, scale = ("hours", 3600) if top >= 6000 else ("minutes", 60) if top >= 100 else ("seconds", 1)
    left = np.zeros(len(per_alg))
    for key, label in PHASES:
        v = np.array([c[key] / scale for c in per_alg.values()])
        ax.barh(names, v, left=left, label=label)
        left += v
    audit = np.array([c["audit_cpu_s"] / scale for c in per_alg.values()])
    if audit.any():
        ax.barh(names, audit, left=left, label="audit (off budget)", hatch="//", color="white", edgecolor="grey")
    ax.invert_yaxis()
    ax.set_xlabel(f"CPU {unit} per completed run (mean)")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3, axis="x")
    fig.savefig(path, dpi=110)
    return True


# --------------------------------------------------------------------------- factual sentences


def _versus_sentences(st: dict) -> list[str]:
    s, w = st["settings"], st["wilcoxon"]
    base, cells = s["baseline"], st["finals"]["cells"]
    if base not in s["algorithms"]:
        return [f"The baseline {_n(base)} is not among the study's algorithms, so no test against it was made."]
    out = []
    for a in s["algorithms"]:
        if a == base:
            continue
        pairs = [(cells[f"{t}|{base}"]["mean"], cells[f"{t}|{a}"]["mean"]) for t in s["tasks"]]
        pairs = [(b, o) for b, o in pairs if b is not None and o is not None]
        if not pairs:
            out.append(f"{_n(base)} and {_n(a)} have no task where both have a final value yet.")
            continue
        hi, lo = sum(b > o for b, o in pairs), sum(b < o for b, o in pairs)
        text = f"{_n(base)}'s mean final best is higher than {_n(a)}'s on {hi} of {len(pairs)} tasks"
        if lo:
            text += f" and lower on {lo}"
        c = w["counts"].get(a, {})
        tests = [v for k, v in w["per_task"].items() if k.endswith(f"|{a}")]
        text += f"; Wilcoxon signed-rank per task (α = {w['alpha']}): {c.get('+', 0)} +, {c.get('≈', 0)} ≈, " \
                f"{c.get('−', 0)} −"
        if tests:
            n_max = max(t["n_nonzero"] for t in tests)
            floor = min_attainable_p(n_max)
            if floor >= w["alpha"]:
                text += (f"; with at most {n_max} non-zero paired differences per task the smallest attainable p "
                         f"is {_p(floor)}, so no per-task difference can be significant")
        pooled = w["pooled"].get(a)
        if pooled:
            text += (f"; pooled over {pooled['n']} (task, seed) pairs of per-task normalised finals: "
                     f"p = {_p(pooled['p'])} ({pooled['sign']})")
        out.append(text + ".")
        paired = _seed_pairs_sentence(s["tasks"], cells, base, a)
        if paired:
            out.append(paired)
    return out


def _seed_pairs_sentence(tasks, cells: dict, base: str, other: str) -> str | None:
    """Per task, on how many shared seeds each of the two has the higher final (both directions),
    naming a direction that holds on every seed: means alone hide it (or invent one)."""
    parts, unanimous = [], []
    for t in tasks:
        b, o = cells.get(f"{t}|{base}"), cells.get(f"{t}|{other}")
        if not b or not o:
            continue
        fb = {s: v for s, v in zip(b["seeds"], b["finals"]) if v is not None}
        fo = {s: v for s, v in zip(o["seeds"], o["finals"]) if v is not None}
        shared = sorted(set(fb) & set(fo))
        if not shared:
            continue
        hi = sum(fb[s] > fo[s] for s in shared)
        lo = sum(fb[s] < fo[s] for s in shared)
        parts.append(f"{t} {hi} higher, {lo} lower, {len(shared) - hi - lo} tied")
        if len(shared) > 1 and max(hi, lo) == len(shared):
            win, lose = (base, other) if hi else (other, base)
            unanimous.append(f"{_n(win)} beats {_n(lose)} on all {len(shared)} seeds of {t} ("
                             + ", ".join(f"{_f(max(fb[s], fo[s]))} vs {_f(min(fb[s], fo[s]))}" for s in shared)
                             + ")")
    if not parts:
        return None
    text = f"Per seed, {_n(base)}'s final against {_n(other)}'s: " + "; ".join(parts)
    if unanimous:
        text += "; consistent: " + "; ".join(unanimous)
    return text + "."


def _rank_sentence(st: dict) -> str | None:
    ranks = st["finals"]["average_rank"]
    if not ranks:
        return None
    order = sorted(ranks, key=lambda a: ranks[a])
    listing = ", ".join(f"{_n(a)} {ranks[a]:.2f}" for a in order)
    best = st["finals"]["best"]
    per_task = "; ".join(f"{t}: {', '.join(_n(a) for a in best[t])}" for t in st["settings"]["tasks"] if best[t])
    return f"Average rank over tasks (1 = best): {listing}. Highest mean final best per task — {per_task}."


def _target_sentences(st: dict) -> list[str]:
    s, ett = st["settings"], st["evaluations_to_target"]
    tgt = s["target"]
    out = []
    for t in s["tasks"]:  # what the target stands on: a mean of few seeds can be one seed's result
        cell = st["finals"]["cells"].get(f"{t}|{tgt}")
        target = ett[t]["target"]
        if target is None or not cell:
            continue
        finals = [v for v in cell["finals"] if v is not None]
        above = sum(v >= target for v in finals)
        out.append(f"{t}: {_n(tgt)}'s final mean {_f(target)} (the target below) is the mean of its seeds' finals "
                   + ", ".join(_f(v) for v in finals) + f"; {above} of {len(finals)} seed(s) reach it.")
    for a in s["algorithms"]:
        if a == tgt:
            continue
        tasks = [t for t in s["tasks"] if ett[t]["target"] is not None]
        if not tasks:
            continue
        reached = [t for t in tasks if ett[t]["evaluations"][a] is not None]
        ratios = [(t, ett[t]["ratio"][a]) for t in reached if ett[t]["ratio"][a] is not None]
        text = f"{_n(a)}'s mean curve reaches {_n(tgt)}'s final mean on {len(reached)} of {len(tasks)} tasks"
        if ratios:
            rs = [r for _, r in ratios]
            text += (f"; evaluations relative to {_n(tgt)}'s own: median {_f(float(np.median(rs)), 2)}× ("
                     + ", ".join(f"{t} {_f(r, 2)}×" for t, r in ratios) + ")")
        out.append(text + ".")
    return out


def _cost_sentence(st: dict) -> str | None:
    per = {a: c for a, c in st["cost"]["per_algorithm"].items() if c["mean_per_run"]}
    if not per:
        return None
    parts = [f"{_n(a)} {_dur(c['mean_per_run']['cpu_s'])} CPU and {_dur(c['mean_per_run']['wall_s'])} wall-clock "
             f"over {c['runs']} run(s)" for a, c in per.items()]
    return ("Mean cost per completed run (CPU: budgeted phases, audits excluded; wall-clock: the whole run, "
            "audits and waiting for a shared CPU included, over however many generations the algorithm "
            "needs for the budget): " + "; ".join(parts) + ".")


def _accuracy_sentences(st: dict) -> list[str]:
    """Taus compared only on the same candidates (inheritance vs the forest on an AIEA member's
    audited generation), with the per-seed count in both directions; other taus stated apart."""
    acc = st["accuracy"]["per_task"]
    if not acc:
        if st["accuracy"]["audited_members"]:
            return ["Audit rows exist but none joins a surrogate score, so no surrogate accuracy is reported."]
        return ["No member has audit rows, so the surrogate's accuracy (tau, survivors' ranks) was not measured."]
    out = []
    for t, per_alg in acc.items():
        for a, gens in per_alg.items():
            pairs = [(i, r) for g in gens for i, r in zip(g.get("tau_inheritance", []), g.get("tau_rf", []))
                     if i is not None and r is not None and np.isfinite(i) and np.isfinite(r)]
            if pairs:
                ti, tr = (float(np.mean(x)) for x in zip(*pairs))
                hi, lo = sum(i > r for i, r in pairs), sum(i < r for i, r in pairs)
                out.append(f"{t}, {_n(a)}'s audited candidates: mean Kendall tau of action inheritance "
                           f"{_f(ti, 2)}, of the RFEA forest on the same candidates {_f(tr, 2)}; inheritance "
                           f"ranks better in {hi} and the forest in {lo} of {len(pairs)} (seed, generation) pairs.")
                continue
            taus = [v for g in gens for v in g["tau"] if v is not None and np.isfinite(v)]
            what = ("its own offspring, a candidate set of its own: not comparable with another algorithm's tau"
                    if _forest_scored(a) else "its own candidates (no forest score stored for them, so no comparison "
                    "with RF on the same set)")
            out.append(f"{t}, {_n(a)}: mean Kendall tau {_f(float(np.mean(taus)), 2) if taus else '—'} over "
                       f"{len(taus)} (seed, generation) pair(s), on {what}.")
    return out


def _member_sentence(st: dict) -> str:
    m = st["members"]
    states: dict[str, list[str]] = {}
    for r in m["not_completed"]:
        states.setdefault(r["status"], []).append(r["run_id"])
    text = f"{len(m['completed'])} of {m['total']} members completed"
    for status, ids in sorted(states.items()):
        text += f", {len(ids)} {status}"
    if m["missing"]:
        text += f", {len(m['missing'])} missing"
    if m["skipped"]:
        text += f", {len(m['skipped'])} skipped"
    return text + "."


def summary_sentences(st: dict) -> list[str]:
    """Plain statements read off the numbers (no judgement beyond them)."""
    out = [_member_sentence(st)]
    if any(c["incomplete"] for c in st["finals"]["cells"].values()):
        out.append("Cells marked * include unfinished members, whose final is their best so far.")
    out += _versus_sentences(st)
    rank = _rank_sentence(st)
    if rank:
        out.append(rank)
    out += _target_sentences(st)
    cost = _cost_sentence(st)
    if cost:
        out.append(cost)
    return out + _accuracy_sentences(st)


# --------------------------------------------------------------------------- sections


def _header(st: dict, generated: str) -> list[str]:
    s, m = st["settings"], st["members"]
    versions = m["code_versions"]
    budgets = ", ".join(f"{t} {v['budget']}" for t, v in s["per_task"].items())
    updates = ", ".join(f"{t} {v['ppo_updates']}" for t, v in s["per_task"].items())
    lines = [f"# Study `{s['name']}`", "",
             f"Generated {generated} · code: {', '.join(versions) if versions else 'no member yet'}"
             + (" (members ran different code versions)" if len(versions) > 1 else ""), "",
             "## Settings", ""]
    lines += _table(["setting", "value"], [
        ["tasks", ", ".join(s["tasks"])],
        ["algorithms", ", ".join(_n(a) for a in s["algorithms"])],
        ["seeds", _seed_text(s["seeds"]) + "".join(
            f"; {_n(a)} only {_seed_text(v)}" for a, v in (s.get("algorithm_seeds") or {}).items() if v != s["seeds"])],
        ["population", str(s["pop_size"])],
        ["budget (real evaluations)", budgets],
        ["PPO updates per training", f"{updates} ({s['ppo_envs']} env(s) × {s['ppo_steps']} steps per update)"],
        ["audited generations", (", ".join(map(str, s["audit"])) or "none") + (
            " (on " + "; ".join(f"{_n(a)} seeds {_seed_text(v)}" for a, v in s["audit_seeds"].items()) + ")"
            if s.get("audit_seeds") and s["audit"] else "")],
        *([["PPO engine / flavour", f"{s.get('ppo_engine') or 'default'} / {s.get('ppo_flavor') or 'default'}"]]
          if s.get("ppo_engine") or s.get("ppo_flavor") else []),
        *([["Eq. 7 reading", s["error_reading"]]] if s.get("error_reading") else []),
        ["baseline (tests) / target (evaluations-to-target)", f"{_n(s['baseline'])} / {_n(s['target'])}"],
    ])
    lines += [f"Notes: {s['notes']}" if s["notes"] else "Notes: none given (settings as above).", ""]
    committed = st.get("committed")
    if committed:
        seeds_in = ", ".join(f"{_n(a)} {len(committed['seeds_in'][a])} of {len(committed['seeds_planned'][a])}"
                             for a in committed["seeds_planned"])
        lines += [f"Built from the committed data alone ({len(committed['shards'])} shard(s): "
                  + ", ".join(f"seeds {_seed_text(sh['seeds'])}" for sh in committed["shards"])
                  + f"; engine {committed['engine']}, code {committed['code_version']}). Seeds in: {seeds_in}.", ""]
    return lines


def _seed_text(seeds: list[int]) -> str:
    from .export import shard_name

    if not seeds:
        return "none"
    return shard_name(seeds).removeprefix("shard-s").replace("_", ", ")


def _members_section(st: dict) -> list[str]:
    m = st["members"]
    lines = ["## Members", "", _member_sentence(st), ""]
    if m["not_completed"]:
        lines += ["Not completed:", ""]
        lines += _table(["run id", "status", "evaluations"],
                        [[f"`{r['run_id']}`", r["status"], f"{r['evals_used']} / {r['budget']}"]
                         for r in m["not_completed"]])
    if m["missing"]:
        label = "Not in the committed data yet" if st.get("committed") else "Missing (never started)"
        lines += [f"{label}: " + ", ".join(f"`{r}`" for r in m["missing"]), ""]
    for rid, why in m["skipped"].items():
        lines += [f"Skipped `{rid}`: {why}.", ""]
    return lines


def _curves_section(st: dict, out_dir: Path, figures: list[str]) -> list[str]:
    lines = ["## Best-so-far reward vs real evaluations (Figs. 7–9)", "",
             "Mean over seeds with a 95 % t-interval band (one seed: the line alone). A mean line stops where "
             "one of its seeds' runs stops.", ""]
    for t in st["settings"]["tasks"]:
        if not st["curves"][t]:
            lines += [f"{t}: no member yet.", ""]
            continue
        name = f"curves-{_slug(t)}.png"
        _curve_figure(t, st, out_dir / name)
        figures.append(name)
        lines += [f"![{t}]({name})", ""]
    return lines


def _finals_section(st: dict) -> list[str]:
    s, fin = st["settings"], st["finals"]
    lines = ["## Final best reward, mean (std) over seeds (Tables I–III)", "",
             "Best mean per task in bold; * = includes unfinished members (best so far); "
             "n = seeds when fewer than the study's.", ""]
    rows = []
    for t in s["tasks"]:
        row = [t]
        for a in s["algorithms"]:
            c = fin["cells"][f"{t}|{a}"]
            if c["mean"] is None:
                row.append("—")
                continue
            text = f"{_f(c['mean'])} ({_f(c['std'])})"
            if a in fin["best"][t]:
                text = f"**{text}**"
            text += "*" if c["incomplete"] else ""
            text += f" n={c['n']}" if c["n"] < len(s["seeds"]) else ""
            row.append(text)
        rows.append(row)
    rows.append(["Average rank"] + [_f(fin["average_rank"].get(a), 2) for a in s["algorithms"]])
    return lines + _table(["task", *(_n(a) for a in s["algorithms"])], rows)


def _wilcoxon_section(st: dict) -> list[str]:
    s, w = st["settings"], st["wilcoxon"]
    base = s["baseline"]
    others = [a for a in s["algorithms"] if a != base]
    lines = [f"## Wilcoxon signed-rank tests, {_n(base)} vs each algorithm (Table IV)", "",
             f"Two-sided, paired by seed, α = {w['alpha']}. + : {_n(base)} significantly higher (by median), "
             f"− : significantly lower, ≈ : no significant difference. Cells: other's mean final, sign, p.", ""]
    if base not in s["algorithms"]:
        return lines + [f"{_n(base)} is not among the study's algorithms: nothing to test against.", ""]
    if not others or not w["per_task"]:
        return lines + ["No pair of algorithms to compare yet.", ""]
    cells = st["finals"]["cells"]
    rows = []
    for t in s["tasks"]:
        row = [t, _f(cells[f"{t}|{base}"]["mean"])]
        for a in others:
            r = w["per_task"].get(f"{t}|{a}")
            row.append("—" if r is None else f"{_f(cells[f'{t}|{a}']['mean'])} {r['sign']} (p = {_p(r['p'])}, "
                                              f"n = {r['n']})")
        rows.append(row)
    rows.append(["+/≈/−", ""] + ["/".join(str(w["counts"][a][k]) for k in SIGNS) for a in others])
    pooled = []
    for a in others:
        r = w["pooled"].get(a)
        pooled.append("—" if r is None else f"{r['sign']} (p = {_p(r['p'])}, n = {r['n']})")
    rows.append(["pooled (normalised)", ""] + pooled)
    lines += _table(["task", _n(base), *(_n(a) for a in others)], rows)
    n_seeds = len(s["seeds"])
    lines += [f"The exact two-sided test's smallest attainable p with n non-zero pairs is 2^(1−n): "
              f"{_p(min_attainable_p(n_seeds))} for this study's {n_seeds} seeds; reaching {ALPHA} needs at least "
              "6 pairs. Zero differences are dropped (ties with identical finals count as ≈ with p = 1); the "
              "pooled test pairs every (task, seed) on finals min-max normalised per task over all its members.",
              ""]
    return lines + _methods_sentence([*w["per_task"].values(), *w["pooled"].values()])


def _methods_sentence(tests: list[dict]) -> list[str]:
    """Where the p-values came from: each test's recorded method, the one scipy was told to use."""
    used: dict[str, int] = {}
    for r in tests:
        used[r["method"]] = used.get(r["method"], 0) + 1
    if not used:
        return []
    parts = [f"{WILCOXON_METHODS[m]} ({k} test{'s' if k > 1 else ''})" for m, k in sorted(used.items())]
    return ["p-values from: " + "; ".join(parts) + ".", ""]


def _target_section(st: dict) -> list[str]:
    s, ett = st["settings"], st["evaluations_to_target"]
    tgt = _n(s["target"])
    lines = [f"## Evaluations to reach {tgt}'s final mean", "",
             f"Smallest number of real evaluations at which an algorithm's mean best-so-far curve reaches {tgt}'s "
             f"mean final best on the task, and its ratio to {tgt}'s own (the paper: AIEA saves about half of GA's "
             "cost). never = not within the evaluations done; * = a seed's run is unfinished, so the mean curve "
             "stops where it stops.", ""]
    cells = st["finals"]["cells"]
    rows = []
    for t in s["tasks"]:
        e = ett[t]
        row = [t, _f(e["target"]), str(e["budget"])]
        for a in s["algorithms"]:
            n, r = e["evaluations"][a], e["ratio"][a]
            text = "—" if e["target"] is None else ("never" if n is None else
                                                    f"{n}" + (f" ({_f(r, 2)}×)" if r is not None else ""))
            row.append(text + ("*" if cells[f"{t}|{a}"]["incomplete"] and text != "—" else ""))
        rows.append(row)
    return lines + _table(["task", f"{tgt} final mean", "budget", *(_n(a) for a in s["algorithms"])], rows)


def _cost_section(st: dict, out_dir: Path, figures: list[str]) -> list[str]:
    s, cost = st["settings"], st["cost"]
    lines = ["## Cost", "",
             "CPU seconds summed from the rows by phase (audits: off budget, apart), wall-clock from the manifest "
             "history (running intervals summed over resumes; a crashed attempt ends at its last written row). "
             "Means over completed runs; CPU per real evaluation over all runs present.", ""]
    rows = []
    for a in s["algorithms"]:
        c = cost["per_algorithm"][a]
        m = c["mean_per_run"]
        row = [_n(a), f"{c['runs']}" + (f" (+{c['incomplete_runs']} unfinished)" if c["incomplete_runs"] else "")]
        row += [_dur(m[k]) if m else "—" for k, _ in PHASES]
        row += [_dur(m["cpu_s"]) if m else "—", _dur(m["audit_cpu_s"]) if m else "—",
                _dur(m["wall_s"]) if m else "—", _dur(c["cpu_s_per_evaluation"])]
        rows.append(row)
    lines += _table(["algorithm", "runs", *(label for _, label in PHASES), "CPU total", "audit CPU", "wall-clock",
                     "CPU / evaluation"], rows)
    lines += ["Per task (mean CPU total / wall-clock per completed run):", ""]
    rows = []
    for t in s["tasks"]:
        row = [t]
        for a in s["algorithms"]:
            m = cost["per_task"][t][a]["mean_per_run"]
            row.append(f"{_dur(m['cpu_s'])} / {_dur(m['wall_s'])}" if m else "—")
        rows.append(row)
    lines += _table(["task", *(_n(a) for a in s["algorithms"])], rows)
    if _cost_figure(st, out_dir / "cost.png"):
        figures.append("cost.png")
        lines += ["![CPU per run by phase](cost.png)", ""]
    return lines


def _accuracy_section(st: dict, out_dir: Path, figures: list[str]) -> list[str]:
    acc = st["accuracy"]["per_task"]
    lines = ["## Surrogate accuracy on audited generations (Figs. 6 and 13)", "",
             "Audited generations train every candidate off budget. Kendall tau-b of a surrogate's score "
             "against the audited real reward, and the survivors' mean true rank among the audited "
             "candidates (1 = best); means over seeds. On an AIEA member's row both surrogates score the "
             "same candidates: action inheritance (r-hat + e; its survivors are the ones selected) and the "
             "RFEA forest fitted on the member's real evaluations so far (its survivors: its top k, k = the "
             "number selected). An RFEA member's row is its forest on its own offspring, another candidate "
             "set, so compare taus within a row, not across rows.", ""]
    if not acc:
        return lines + _accuracy_sentences(st) + [""]
    rows = []
    for t, per_alg in acc.items():
        name = f"accuracy-{_slug(t)}.png"
        _accuracy_figure(t, per_alg, out_dir / name)
        figures.append(name)
        for a, gens in per_alg.items():
            for g in gens:
                cands = sorted(set(g["candidates"]))
                rf = _forest_scored(a)
                # statistics from before tau_inheritance existed: an AIEA member's own tau is inheritance's
                ti, tr = (None, g["tau_mean"]) if rf else (g.get("tau_inheritance_mean", g["tau_mean"]),
                                                            g.get("tau_rf_mean"))
                ri, rr = ((None, g["survivor_rank_mean"]) if rf else
                          (g.get("rank_inheritance_mean", g["survivor_rank_mean"]), g.get("rank_rf_mean")))
                rows.append([t, _n(a), str(g["generation"]), str(len(g["seeds"])), "/".join(map(str, cands)),
                             _f(ti, 2), _f(tr, 2), _f(ri, 2), _f(rr, 2)])
    lines += _table(["task", "algorithm", "generation", "seeds", "candidates", "tau: inheritance", "tau: RF",
                     "survivors' rank: inheritance", "survivors' rank: RF"], rows)
    lines += [f"![{t} accuracy](accuracy-{_slug(t)}.png)" for t in acc] + [""]
    lines += _eq7_section(acc)
    missing = [a for a in st["settings"]["algorithms"] if not any(a in per for per in acc.values())]
    if missing:
        lines += ["No accuracy for " + ", ".join(_n(a) for a in missing)
                  + " (no surrogate scores joined to audit rows: no surrogate, or no audited generation).", ""]
    return lines


def _eq7_section(acc: dict) -> list[str]:
    """Eq. 7's two readings on the same audited candidates: tau of r-hat alone and of r-hat + e
    under each reading, per (seed, generation), with how often adding e helps or hurts."""
    rows, per_seed = [], []
    for t, per_alg in acc.items():
        for a, gens in per_alg.items():
            for g in gens:
                trip = list(zip(g["seeds"], g.get("tau_r_hat", []), g.get("tau_error_column", []),
                                g.get("tau_error_additive", [])))
                for seed, r, c, d in trip:
                    if r is None or c is None or d is None:
                        continue
                    per_seed.append((r, c, d))
                    rows.append([t, _n(a), str(g["generation"]), str(seed), _f(r, 3), _f(c, 3), _f(d, 3)])
    if not rows:
        return []

    def count(k: int) -> str:
        better = sum(x[k] > x[0] for x in per_seed)
        worse = sum(x[k] < x[0] for x in per_seed)
        return f"higher than r-hat's in {better}, lower in {worse}, equal in {len(per_seed) - better - worse}"

    return ["### Eq. 7's two readings on the same candidates", "",
            "r-hat is the inherited actions' reward; e is the matched design's error estimate under the "
            "column reading (column j of a*_m replaced by random actions, the authors' code) and the "
            "additive one (random numbers added to column j, a*_m + r_j as the paper writes it), both "
            "from the design's own error stream (replays only). Kendall tau-b against the audited reward.",
            "", *_table(["task", "algorithm", "generation", "seed", "tau: r-hat", "tau: r-hat + e (column)",
                         "tau: r-hat + e (additive)"], rows),
            f"Over {len(per_seed)} (seed, generation) pairs: tau with e (column) {count(1)}; with e (additive) "
            f"{count(2)}.", ""]


def _km_figure(task: str, claim: dict, path: Path) -> None:
    """Kaplan-Meier curves of evaluations and CPU to the target (fraction of seeds not yet there)."""
    fig = Figure(figsize=(9.0, 3.6), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, what, label in ((axes[0], "evaluations", "real evaluations"), (axes[1], "cpu_s", "CPU hours paid")):
        scale = 3600.0 if what == "cpu_s" else 1.0
        for a, sv in claim[what].items():
            km = sv["kaplan_meier"]
            x = [0.0] + [t / scale for t in km["times"]]
            y = [1.0] + km["survival"]
            longest = max((v["time"] for v in sv["per_seed"].values()), default=0.0) / scale
            ax.step(x + [max(longest, x[-1])], y + [y[-1]], where="post", color=_colour(a),
                    label=f"{_n(a)} ({sv['reached']}/{sv['n']} reached)")
        ax.set_xlabel(label)
        ax.set_ylabel("seeds not yet at the target")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    fig.suptitle(f"{task}: Kaplan-Meier, time to {_f(claim['target'], 3)} ({claim['target_rule']})", fontsize="medium")
    fig.savefig(path, dpi=110)


def _claim_section(st: dict, out_dir: Path, figures: list[str]) -> list[str]:
    claim = st.get("claim")
    if not claim:
        return []
    lines = ["## The claim's statistics: per-seed finals, rank tests, effect sizes, time to target", "",
             "Finals of every seed; the baseline against each algorithm by the Wilcoxon rank-sum test (the "
             "paper's Table IV, all seeds of each) and the signed-rank test paired by seed; the mean paired "
             "difference and Cliff's delta with 95 % bootstrap intervals (10,000 resamples, fixed seed). Time to "
             "the target per seed is censored data: a seed that never reaches it is censored at its last "
             "evaluation (or the CPU it had paid), not dropped; Kaplan-Meier medians and the log-rank test. CPU "
             "is what each run paid up to that evaluation (its trainings' group shares, a* recording, and "
             "every generation's surrogate and error-estimation CPU so far), not an average.", ""]
    for t, c in claim.items():
        algs = list(c["finals"])
        finals = {a: {int(s): v for s, v in c["finals"][a].items()} for a in algs}  # JSON keys are strings
        seeds = sorted({s for v in finals.values() for s in v})
        lines += [f"### {t}", "", "Per-seed finals:", ""]
        lines += _table(["seed", *[_n(a) for a in algs]],
                        [[str(s), *[_f(finals[a].get(s), 3) for a in algs]] for s in seeds])
        if c["target"] is None:
            lines += ["No target (the target algorithm has no final yet).", ""]
            continue
        lines += [f"Target: {_f(c['target'], 3)}, {c['target_rule']}.", ""]
        rows = []
        for a, vs in c["versus"].items():
            rs, sr = vs["rank_sum"], vs["signed_rank"]
            md, cd = vs["mean_paired_difference"], vs["cliffs_delta"]

            def ci(e):
                return f"{_f(e['estimate'], 3)} [{_f(e['low'], 3)}, {_f(e['high'], 3)}]"

            lr_e, lr_c = vs.get("log_rank_evaluations"), vs.get("log_rank_cpu_s")
            rows.append([f"{_n(st['settings']['baseline'])} vs {_n(a)}", f"{rs['n_a']} / {rs['n_b']}", _p(rs["p"]),
                         f"{len(vs['seeds_paired'])}", _p(sr["p"]), ci(md), ci(cd),
                         _p(lr_e["p"]) if lr_e else "—", _p(lr_c["p"]) if lr_c else "—"])
        if rows:
            lines += _table(["comparison", "seeds", "rank-sum p", "pairs", "signed-rank p",
                             "mean paired difference [95 % CI]", "Cliff's delta [95 % CI]",
                             "log-rank p (evaluations)", "log-rank p (CPU)"], rows)
        rows = []
        for a in algs:
            ev, cpu = c["evaluations"].get(a), c["cpu_s"].get(a)
            if not ev:
                continue
            med_e, med_c = ev["kaplan_meier"]["median"], cpu["kaplan_meier"]["median"]
            rows.append([_n(a), f"{ev['reached']}/{ev['n']}", "—" if med_e is None else f"{med_e:.0f}",
                         _dur(med_c), ", ".join(f"{s}: {v['time']:.0f}{'' if v['reached'] else '+'}"
                                                for s, v in sorted(ev["per_seed"].items(), key=lambda x: int(x[0])))])
        lines += _table(["algorithm", "seeds reaching the target", "median evaluations (KM)", "median CPU (KM)",
                         "evaluations per seed (+ = censored)"], rows)
        name = f"time-to-target-{_slug(t)}.png"
        _km_figure(t, c, out_dir / name)
        figures.append(name)
        lines += [f"![{t} time to target]({name})", ""]
    return lines


def write_report(spec: StudySpec, root: str | Path | None, out_dir: str | Path, data_dir: str | Path | None = None) -> Path:
    """Write ``out_dir/report.md`` (+ PNGs, relative links), ``report.html``, ``report.json``; return the .md path.

    ``data_dir``: build from a study's committed shards there (``export.read_committed``), not the archive."""
    if data_dir is None:
        return render_report(study_stats(spec, root), out_dir)
    from .export import read_committed

    data, provenance = read_committed(spec, data_dir)
    st = study_stats(spec, data_dir, data=data)
    st["committed"] = {**provenance, "seeds_in": {a: sorted(m.seed for m in data.members if m.algorithm == a)
                                                  for a in spec.algorithms},
                       "seeds_planned": {a: list(spec.seeds_of(a)) for a in spec.algorithms}}
    return render_report(st, out_dir)


def render_report(st: dict, out_dir: str | Path, generated: str | None = None) -> Path:
    """The report files of ``st`` (``study_stats``, or the statistics of an earlier report.json)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    generated = generated or datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    figures: list[str] = []
    summary = summary_sentences(st)
    lines = _header(st, generated) + _members_section(st)
    lines += ["## Summary", "", *[f"- {s}" for s in summary], ""]
    lines += _curves_section(st, out_dir, figures)
    lines += _finals_section(st)
    lines += _wilcoxon_section(st)
    lines += _target_section(st)
    lines += _cost_section(st, out_dir, figures)
    lines += _accuracy_section(st, out_dir, figures)
    lines += _claim_section(st, out_dir, figures)
    md = out_dir / "report.md"
    text = "\n".join(lines)
    md.write_text(text, encoding="utf-8")
    (out_dir / "report.html").write_text(html_page(text, title=f"Study {st['settings']['name']}"), encoding="utf-8")
    doc: dict[str, Any] = {"generated_at": generated, "summary": summary, "figures": figures, **st}
    (out_dir / "report.json").write_text(json.dumps(doc, indent=1, ensure_ascii=False, allow_nan=False))
    return md
