"""The corrected reading of docs/studies/walker6 (issue 28, item 6), recomputed from its committed
report.json: the README's paragraph must say what the committed numbers say."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from aiea_service.evolution import ga
from aiea_service.evolution.aiea import n_selected

REPORT = json.loads((Path(__file__).parents[2] / "docs" / "studies" / "walker6" / "report.json").read_text())
ACC = REPORT["accuracy"]["per_task"]["Walker-v0"]


def test_r_hat_alone_beats_the_forest_on_all_six_seeds():
    (aiea,), (noe,) = ACC["aiea"], ACC["aiea-noe"]
    assert aiea["tau_rf"] == noe["tau_rf"]  # the same candidates (the forest's scores are identical)
    r_hat, rf, with_e = np.array(noe["tau_inheritance"]), np.array(noe["tau_rf"]), np.array(aiea["tau_inheritance"])
    assert (r_hat > rf).sum() == 6
    assert stats.wilcoxon(r_hat, rf, method="exact").pvalue == pytest.approx(0.03125)
    assert stats.wilcoxon(with_e, rf, method="exact").pvalue == pytest.approx(0.3125)
    assert round(float(r_hat.mean()), 2) == 0.37 and round(float(rf.mean()), 2) == 0.30
    # adding e lowers tau on 4 of the 5 seeds where it changes it
    d = np.round(with_e - r_hat, 12)
    assert (d < 0).sum() == 4 and (d > 0).sum() == 1 and (d == 0).sum() == 1


def _model_costs(sizes: list[int], updates: int = 64) -> list[float]:
    a, b = 0.026, 0.133
    out = []
    for g in sizes:
        out += [(updates + 500 / 128) * (a + b / g) + 0.25] * g
    return out[:100]


def _sizes(next_k) -> list[int]:
    n, out = 20, [20]
    while n < 100:
        k = next_k(n)
        out.append(k)
        n += k
    return out


def test_cpu_to_gas_level_from_group_costs_not_averages():
    aiea = _model_costs(_sizes(lambda n: n_selected(20, n, 100)))
    gas = _model_costs(_sizes(lambda n: min(20 - ga.survivors(20, n, 100), 100 - n)))
    reach = REPORT["evaluations_to_target"]["Walker-v0"]["evaluations"]
    assert (reach["aiea"], reach["ga"], reach["aiea-noe"]) == (86, 97, 60)
    cost = {a: REPORT["cost"]["per_algorithm"][a]["mean_per_run"]["cpu_s"] for a in ("aiea", "ga", "aiea-noe")}
    by_average = 86 * cost["aiea"] / (97 * cost["ga"])
    model = sum(aiea[:86]) / sum(gas[:97])
    scaled = (sum(aiea[:86]) / sum(aiea) * cost["aiea"]) / (sum(gas[:97]) / sum(gas) * cost["ga"])
    noe = (sum(aiea[:60]) / sum(aiea) * cost["aiea-noe"]) / (sum(gas[:97]) / sum(gas) * cost["ga"])
    assert round(by_average, 2) == 1.25 and round(model, 2) == 1.13 and round(scaled, 2) == 1.01
    assert round(noe, 2) == 0.60
