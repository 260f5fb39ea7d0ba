"""Surrogate accuracy from audited generations (the paper's Figs. 6 and 13).

An audited generation has every candidate trained for real (off budget). Kendall's tau between
the surrogate scores and the true rewards says how well the surrogate ranks; the survivors'
true ranks say whether the ones it chose were really among the best.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def kendall_tau(x, y) -> float:
    """Kendall's tau-b (ties handled), O(n^2): generations are small."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    if n < 2:
        return float("nan")
    dx = np.sign(x[:, None] - x[None, :])
    dy = np.sign(y[:, None] - y[None, :])
    iu = np.triu_indices(n, 1)
    s = float((dx[iu] * dy[iu]).sum())
    tx = float((dx[iu] != 0).sum())
    ty = float((dy[iu] != 0).sum())
    return s / np.sqrt(tx * ty) if tx and ty else float("nan")


@dataclass
class GenerationAccuracy:
    generation: int
    candidates: int
    tau: float  # Kendall tau between surrogate score and true reward
    survivor_true_ranks: list[int]  # 1 = best true reward of the generation


def accuracy_from_rows(rows: list[dict]) -> list[GenerationAccuracy]:
    """From archive rows: surrogate rows (score, selected) joined to audit rows by candidate_id."""
    score = {r["candidate_id"]: (r["generation"], r["score"], r["selected"]) for r in rows
             if r["kind"] == "surrogate" and r.get("score") is not None}
    truth = {r["candidate_id"]: r["real_reward"] for r in rows if r["kind"] == "audit" and r["status"] == "ok"}
    by_gen: dict[int, list[tuple[float, float, bool]]] = {}
    for cid, (g, s, sel) in score.items():
        if cid in truth:
            by_gen.setdefault(g, []).append((s, truth[cid], bool(sel)))
    out = []
    for g in sorted(by_gen):
        s, t, sel = map(np.array, zip(*by_gen[g]))
        rank = np.empty(len(t), dtype=int)
        rank[np.argsort(-t, kind="stable")] = np.arange(1, len(t) + 1)
        out.append(GenerationAccuracy(g, len(t), kendall_tau(s, t), sorted(rank[sel].tolist())))
    return out
