"""The run detail's ``best_so_far``: the curve the run and compare pages draw, served by the API."""

from __future__ import annotations

from aiea_service.archive import RunWriter
from aiea_service.config import RunConfig

from .conftest import TINY, launch


def running_best(rows: list[dict]) -> list[float | None]:
    best, out = None, []
    for r in sorted(rows, key=lambda r: r["eval_id"]):
        if r["status"] == "ok" and r["real_reward"] is not None:
            best = r["real_reward"] if best is None else max(best, r["real_reward"])
        out.append(best)
    return out


def test_best_so_far_is_the_running_best_of_the_real_rows(client, manager, factory):
    factory.kwargs["fail_eval_ids"] = (0,)  # a failure first: no best yet after one evaluation
    run_id = launch(client)
    assert manager.wait([run_id], timeout=60)
    d = client.get(f"/api/runs/{run_id}").json()
    real = client.get(f"/api/runs/{run_id}/evaluations", params={"kind": "real", "limit": 100}).json()["items"]
    assert real and len(d["best_so_far"]) == d["evals_used"] == len(real)
    assert d["best_so_far"] == running_best(real)
    assert d["best_so_far"][0] is None and d["best_so_far"][-1] == d["best_reward"]
    ys = [y for y in d["best_so_far"] if y is not None]
    assert len(ys) == len(real) - 1 and ys == sorted(ys)


def test_a_run_without_evaluations_has_an_empty_curve(client, archive):
    RunWriter.create("no-evals", RunConfig(**TINY).model_dump(), root=archive).close()
    assert client.get("/api/runs/no-evals").json()["best_so_far"] == []
