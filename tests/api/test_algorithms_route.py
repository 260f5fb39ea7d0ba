"""``GET /api/algorithms`` serves the algorithm registry; the dashboard reads it instead of its own lists."""

import re
from pathlib import Path

from aiea_service.evolution.registry import ALGORITHMS

STATIC = Path(__file__).resolve().parents[2] / "api" / "static"


def test_algorithms_route_is_the_registry_and_open(client):
    r = client.get("/api/algorithms")  # no token: GET routes are read-only and open
    assert r.status_code == 200
    got = r.json()
    assert [a["name"] for a in got] == list(ALGORITHMS)  # every entry, in the registry's order
    aiea, bo, rfea = ({a["name"]: a for a in got}[n] for n in ("aiea", "bo", "rfea"))
    assert aiea == {"name": "aiea", "label": "AIEA", "summary": ALGORITHMS["aiea"].summary, "uses_surrogate": True,
                    "audit_scores": "inheritance", "variants": ["paper", "code"], "colour": ALGORITHMS["aiea"].colour}
    assert bo["variants"] == ["paper", "mutants"] and bo["uses_surrogate"] and bo["audit_scores"] == "gp"
    assert rfea["uses_surrogate"] and rfea["audit_scores"] == "forest"
    assert {a["name"] for a in got if not a["uses_surrogate"]} == {"ga", "gac"}
    assert all(re.fullmatch("#[0-9a-f]{6}", a["colour"]) for a in got) and len({a["colour"] for a in got}) == len(got)


def test_algorithms_route_is_in_the_openapi_schema(client):
    op = client.get("/openapi.json").json()["paths"]["/api/algorithms"]["get"]
    assert op["operationId"] == "list_algorithms" and "security" not in op


def test_dashboard_has_no_algorithm_list_of_its_own():
    for f in ("api.js", "charts.js", "views/launch.js", "views/runs.js", "views/compare.js"):
        text = (STATIC / f).read_text()
        assert '"aiea-noe"' not in text and "ALGORITHMS" not in text, f
        assert "mutants," not in text and "paper,code" not in text, f  # variants come from the registry too
    assert 'api("/api/algorithms")' in (STATIC / "api.js").read_text()
    charts = (STATIC / "charts.js").read_text()
    assert not any(a.colour in charts for a in ALGORITHMS.values())  # the colours come from the route too
