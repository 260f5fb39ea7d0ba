"""Surrogate accuracy from audited generations (the paper's Figs. 6 and 13).

An audited generation has every candidate trained for real (off budget). Kendall's tau between
the surrogate scores and the true rewards says how well the surrogate ranks; the survivors'
true ranks say whether the ones it chose were really among the best.

Fig. 13 compares action inheritance with RFEA's random forest **on the same candidates**: in an
audited AIEA generation the run also stores the forest's prediction of every candidate
(``rf_score``, fitted on the run's real evaluations so far, as RFEA fits it), so both taus come
from one candidate set. An RFEA run's own tau is over its own offspring, another set: its
``tau_rf`` is not comparable with an AIEA run's ``tau_inheritance``.

Eq. 7 on the same candidates: tau of r-hat alone, of r-hat + e under the column reading and of
r-hat + e under the additive reading (``error_column`` / ``error_additive``, stored on the
surrogate rows of audited generations from schema version 3 on).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import kendalltau

from .registry import ALGORITHMS, FOREST, INHERITANCE


def kendall_tau(x, y) -> float:
    """Kendall's tau-b (ties handled), scipy's; NaN under 2 pairs or when a side is constant."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 2:  # scipy warns there and answers NaN anyway
        return float("nan")
    tau = float(kendalltau(x, y, variant="b").statistic)
    # scipy divides by two square roots: 12 places drop its last-bit noise (a perfect ranking is 1, not 0.99..9)
    return round(tau, 12) if math.isfinite(tau) else tau


@dataclass
class GenerationAccuracy:
    """One audited generation. ``tau`` / ``survivor_true_ranks``: the run's own surrogate (AIEA's
    r-hat + e, RFEA's forest, BO's GP mean). ``*_inheritance`` / ``*_rf``: action inheritance and
    the RFEA forest on the same candidates (None where the run has no such score)."""

    generation: int
    candidates: int
    tau: float  # Kendall tau between the run's own surrogate score and the true reward
    survivor_true_ranks: list[int]  # 1 = best true reward of the generation
    tau_inheritance: float | None = None
    tau_rf: float | None = None
    survivor_rank_inheritance: list[int] | None = None  # true ranks of the candidates it selected
    survivor_rank_rf: list[int] | None = None  # true ranks of the forest's top k (k = the selected count)
    # Eq. 7's readings on the same candidates (evolution/readings.py; None where not stored):
    tau_r_hat: float | None = None  # r-hat alone (no error term)
    tau_error_column: float | None = None  # r-hat + e, column j replaced (the authors' code)
    tau_error_additive: float | None = None  # r-hat + e, noise added to column j (the paper's a*_m + r_j)

    def as_json(self) -> dict:
        """The ``aiea accuracy --json`` record (NaN as None)."""
        def clean(v):
            return None if isinstance(v, float) and not np.isfinite(v) else v

        return {"generation": self.generation, "candidates": self.candidates,
                "tau_inheritance": clean(self.tau_inheritance), "tau_rf": clean(self.tau_rf),
                "survivor_rank_inheritance": self.survivor_rank_inheritance,
                "survivor_rank_rf": self.survivor_rank_rf,
                "tau_r_hat": clean(self.tau_r_hat), "tau_error_column": clean(self.tau_error_column),
                "tau_error_additive": clean(self.tau_error_additive)}


def _ranks(truth: np.ndarray) -> np.ndarray:
    rank = np.empty(len(truth), dtype=int)
    rank[np.argsort(-truth, kind="stable")] = np.arange(1, len(truth) + 1)
    return rank


def _top_k(score: np.ndarray, k: int) -> np.ndarray:
    order = sorted(range(len(score)), key=lambda i: (-score[i], i))  # the selection's tie-break
    return np.array(order[:k], dtype=int)


def accuracy_from_rows(rows: list[dict], algorithm: str | None = None) -> list[GenerationAccuracy]:
    """From archive rows: surrogate rows (score, selected, rf_score) joined to audit rows by candidate_id.

    ``algorithm`` (the run's) says what its own score is, its registry entry's ``audit_scores``:
    action inheritance for the AIEA family (also recognised by ``matched_eval_id``), the forest for
    RFEA. Only audit rows with status ok count; the candidate set of a generation is the same for
    every tau in its record.
    """
    entry = ALGORITHMS.get(algorithm) if algorithm else None  # an archive may hold a run of one since removed
    own_scores = entry.audit_scores if entry else None
    truth = {r["candidate_id"]: r["real_reward"] for r in rows if r["kind"] == "audit" and r["status"] == "ok"}
    by_gen: dict[int, list[tuple]] = {}
    for r in rows:
        if r["kind"] == "surrogate" and r.get("score") is not None and r["candidate_id"] in truth:
            inherited = r.get("matched_eval_id") is not None or own_scores == INHERITANCE
            by_gen.setdefault(r["generation"], []).append(
                (r["score"], truth[r["candidate_id"]], bool(r["selected"]), inherited, r.get("rf_score"),
                 r.get("surrogate_reward"), r.get("error_column"), r.get("error_additive")))
    out = []
    for g in sorted(by_gen):
        s, t, sel, inh, rf, r_hat, e_col, e_add = zip(*by_gen[g])
        s, t, sel = np.array(s, float), np.array(t, float), np.array(sel, bool)
        rank = _ranks(t)
        own_tau, own_ranks = kendall_tau(s, t), sorted(rank[sel].tolist())
        acc = GenerationAccuracy(g, len(t), own_tau, own_ranks)
        if all(inh):
            acc.tau_inheritance, acc.survivor_rank_inheritance = own_tau, own_ranks
            if all(v is not None for v in rf):
                rf = np.array(rf, float)
                acc.tau_rf = kendall_tau(rf, t)
                acc.survivor_rank_rf = sorted(rank[_top_k(rf, int(sel.sum()))].tolist())
            if all(v is not None for v in r_hat):
                r_hat = np.array(r_hat, float)
                acc.tau_r_hat = kendall_tau(r_hat, t)
                if all(v is not None for v in e_col + e_add):
                    acc.tau_error_column = kendall_tau(r_hat + np.array(e_col, float), t)
                    acc.tau_error_additive = kendall_tau(r_hat + np.array(e_add, float), t)
        elif own_scores == FOREST:
            acc.tau_rf, acc.survivor_rank_rf = own_tau, own_ranks
        out.append(acc)
    return out
