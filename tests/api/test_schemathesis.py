"""Property-based tests of every operation from the OpenAPI document (schemathesis): no 5xx, and every
response conforms to the documented status codes, content types and schemas.

The event streams are left out (they end only with their run). Run launches are harmless: the manager's
evaluator cancels every run at its first training, so a generated config costs a folder and a thread.
The archive holds one finished run with the shortest valid id, "0" (where generated ids tend to start),
so some generated requests reach real rows; frames come from a stand-in for the Ray task.
"""

from __future__ import annotations

import shutil
import tempfile
import threading
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from aiea_service.config import RunConfig
from aiea_service.evolution.evaluator import RunCancelled
from api import create_app
from workers.manager import RunManager

from .conftest import AUTH, TINY, TOKEN, Factory

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]
SEEN: dict[str, set[int]] = {}  # operation -> status codes answered
CASES: dict[str, int] = {}  # operation -> cases sent


class CancelsAtOnce:
    """An evaluator under which every run stops at its first training (status ``cancelled``)."""

    def __init__(self):
        self.cancel = threading.Event()

    def evaluate(self, requests, progress=None):
        raise RunCancelled("schemathesis runs stop at once")

    def rollout(self, *args, **kwargs):
        raise RunCancelled("schemathesis runs stop at once")

    def close(self):
        pass


def fake_frames(manager, task, body, actions, every):
    """Stand-in for the Ray task (this test starts no Ray): rollout_geometry's shape."""
    quad = [[0.0, 0.1], [0.1, 0.1], [0.1, 0.0], [0.0, 0.0]]
    ground = [[-1.0, 0.0], [1.0, 0.0], [1.0, -0.1], [-1.0, -0.1]]
    return {"world": [{"corners": ground, "material": 5, "object": "ground"}],
            "frames": [{"step": s, "robot_com": [0.05, 0.05],
                        "polygons": [{"corners": quad, "material": 3, "object": "robot"}]}
                       for s in range(0, len(actions) + 1, every)]}


# schemathesis.pytest.from_fixture needs pytest internals that pytest 9 no longer has, so the app (and its
# archive) exist from import on; the module fixture seeds the run and cleans up.
ROOT = Path(tempfile.mkdtemp(prefix="aiea-schemathesis-")) / "archive"
ROOT.mkdir()
MANAGER = RunManager(ROOT, evaluator_factory=lambda m: CancelsAtOnce(), max_concurrent=1)
APP = create_app(ROOT, manager=MANAGER, token=TOKEN)
schema = schemathesis.openapi.from_asgi("/openapi.json", APP).exclude(operation_id=["run_events", "all_events"])


@pytest.fixture(scope="module", autouse=True)
def archive_with_a_run():
    from schemathesis.python import asgi

    from api import app as app_module

    seeded = RunManager(ROOT, evaluator_factory=Factory())
    seeded.launch(RunConfig(**TINY, run_id="0"))
    assert seeded.wait(timeout=60)
    seeded.close()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(app_module, "_ray_frames", fake_frames)
        yield
    try:
        asgi.shutdown_lifespans()  # the app's lifespan, which schemathesis started and keeps
    finally:
        MANAGER.close(cancel=True, timeout=30)
        shutil.rmtree(ROOT.parent, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=20, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_errors(case):
    response = case.call_and_validate(headers=AUTH, checks=CHECKS)
    SEEN.setdefault(case.operation.label, set()).add(response.status_code)
    CASES[case.operation.label] = CASES.get(case.operation.label, 0) + 1


def test_every_operation_was_exercised():
    """Runs after the parametrised test (file order): all 14 non-stream operations, none with a 5xx."""
    if not SEEN:
        pytest.skip("the schemathesis test did not run (deselected)")
    assert len(SEEN) == 14, sorted(SEEN)
    assert not any(code >= 500 for codes in SEEN.values() for code in codes), SEEN
    assert 201 in SEEN["POST /api/runs"]  # some generated configs (the documented example at least) launched
    print(f"schemathesis: {sum(CASES.values())} cases over {len(CASES)} operations;",
          {op: sorted(codes) for op, codes in sorted(SEEN.items())})
