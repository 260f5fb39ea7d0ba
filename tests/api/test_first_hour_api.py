"""A newcomer's first calls (issue 31): the estimate and presets, API docs served offline, a clear 422 for curl."""

from __future__ import annotations

import io

from .conftest import AUTH, TINY


def test_estimate_prices_a_config_in_minutes_and_quick_is_far_below_paper(client):
    quick = client.post("/api/estimate", json={"task": "Walker-v0", "pop_size": 8, "max_evals": 16, "ppo_updates": 20})
    paper = client.post("/api/estimate", json={"task": "Walker-v0"})
    assert quick.status_code == paper.status_code == 200
    q, p = quick.json(), paper.json()
    assert p["trainings"] == 100 and p["ppo_updates"] == 500 and p["budget"] == 100
    assert 20 < p["cpu_minutes"] < 120 and q["cpu_minutes"] < 5 < p["cpu_minutes"] / 5  # paper ~ an hour on 2 vCPUs
    assert "min CPU" in p["text"] and "0.0 h" not in p["text"]
    bad = client.post("/api/estimate", json={"task": "Walkr-v0"})
    assert bad.status_code == 422


def test_presets_quick_first_and_paper_settings(client):
    r = client.get("/api/presets", params={"task": "Walker-v0"})
    assert r.status_code == 200
    by = {p["name"]: p for p in r.json()}
    assert list(by) == ["quick", "paper"]
    assert by["paper"]["fields"] == {"pop_size": 20, "max_evals": None, "ppo_updates": None, "audit": []}
    assert by["quick"]["fields"]["audit"] == [1]  # the quick run shows Kendall tau
    assert by["quick"]["estimate"]["cpu_minutes"] < by["paper"]["estimate"]["cpu_minutes"]
    launched = client.post("/api/runs", json={"task": "Walker-v0", **by["quick"]["fields"]}, headers=AUTH)
    assert launched.status_code == 201  # a preset's fields are a valid run config as they are


def test_a_body_without_json_content_type_says_so(client):
    r = client.post("/api/runs", content=b'{"task": "Walker-v0"}', headers={**AUTH, "Content-Type":
                                                                          "application/x-www-form-urlencoded"})
    assert r.status_code == 422
    assert "Content-Type: application/json" in r.json()["detail"][0]["msg"]
    ok = client.post("/api/runs", json=TINY, headers=AUTH)
    assert ok.status_code == 201


def test_swagger_ui_and_redoc_come_from_this_server(client):
    docs = client.get("/docs").text
    for asset in ("/docs/assets/swagger-ui-bundle.js", "/docs/assets/swagger-ui.css", "/static/swagger-init.js"):
        assert asset in docs
        r = client.get(asset)
        assert r.status_code == 200 and len(r.content) > 100, asset
    assert "SwaggerUIBundle" in client.get("/docs/assets/swagger-ui-bundle.js").text[:200000]
    redoc = client.get("/redoc")
    assert "/docs/assets/redoc.standalone.js" in redoc.text and "worker-src 'self' blob:" in \
        redoc.headers["content-security-policy"]
    assert client.get("/docs/assets/core.py").status_code == 404
    spec = client.get("/openapi.json").json()
    assert spec["components"]["securitySchemes"]["HTTPBearer"]["scheme"] == "bearer"  # Swagger's Authorize box


def test_serve_prints_generations_and_finished_runs():
    from api.serve import run_lines

    out = io.StringIO()
    listener = run_lines(out)
    listener("r1", {"event": "generation", "generation": 2, "evals_used": 6, "budget": 8, "best_reward": 0.5})
    listener("r1", {"event": "evaluation", "eval_id": 3})
    listener("r1", {"event": "status", "status": "running"})
    listener("r1", {"event": "status", "status": "completed"})
    assert out.getvalue().splitlines() == ["aiea serve: run r1: generation 2, 6/8 real evaluations, best 0.5000",
                                           "aiea serve: run r1 completed"]
