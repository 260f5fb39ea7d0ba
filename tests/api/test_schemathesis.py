"""Property-based tests of every operation from the OpenAPI document (schemathesis): no 5xx, and every
response conforms to the documented status codes, content types and schemas.

One self-contained test (it does not depend on file order or on another test having run): it draws
cases for all operations, positive and negative, and with NaN / Infinity put into JSON bodies (which
JSON forbids but Python's parser, and so FastAPI's, accepts), then checks that every non-stream
operation was exercised and none answered 5xx.

The event streams are left out (they end only with their run). Run launches are harmless: the manager's
evaluator cancels every run at its first training, so a generated config costs a folder and a thread.
The archive holds one finished run with the shortest valid id, "0" (where generated ids tend to start),
so some generated requests reach real rows; frames come from a stand-in for the Ray task
(``app.dependency_overrides``).
"""

from __future__ import annotations

import math
import threading

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from aiea_service.config import RunConfig
from aiea_service.evolution.evaluator import RunCancelled
from api import Settings, create_app
from workers.manager import RunManager

from .conftest import AUTH, TINY, TOKEN, Factory

pytestmark = pytest.mark.slow  # property-based: hundreds of requests over every operation

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]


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


async def fake_frames(task, body, actions, every):
    """Stand-in for the Ray task (this test starts no Ray): rollout_geometry's shape."""
    quad = [[0.0, 0.1], [0.1, 0.1], [0.1, 0.0], [0.0, 0.0]]
    ground = [[-1.0, 0.0], [1.0, 0.0], [1.0, -0.1], [-1.0, -0.1]]
    return {"world": [{"corners": ground, "material": 5, "object": "ground"}],
            "frames": [{"step": s, "robot_com": [0.05, 0.05],
                        "polygons": [{"corners": quad, "material": 3, "object": "robot"}]}
                       for s in range(0, len(actions) + 1, every)]}


async def fake_export(task, run_id, row, policy):
    """Stand-in for the export's Ray task (the archive's policies are fakes, and this test starts no Ray)."""
    return b"PK\x05\x06" + bytes(18)  # an empty zip


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """The app over an archive of its own, with one finished run "0", and its OpenAPI schema: made here, not at import,
    so the test needs no other module (or test) to have run first and a deselected module leaves nothing behind."""
    from schemathesis.python import asgi

    from api.deps import get_frame_source
    from api.routes.export import get_export_source

    root = tmp_path_factory.mktemp("schemathesis") / "archive"
    root.mkdir()
    seeded = RunManager(root, evaluator_factory=Factory())
    seeded.launch(RunConfig(**TINY, run_id="0"))
    assert seeded.wait(timeout=60)
    seeded.close()
    manager = RunManager(root, evaluator_factory=lambda m: CancelsAtOnce(), max_concurrent=1)
    app = create_app(Settings(archive=root, token=TOKEN, allowed_hosts=["testserver", "localhost"]), manager=manager)
    app.dependency_overrides[get_frame_source] = lambda: fake_frames  # the frames' Ray task
    app.dependency_overrides[get_export_source] = lambda: fake_export  # and the export's
    schema = schemathesis.openapi.from_asgi("/openapi.json", app).exclude(operation_id=["run_events", "all_events"])
    try:
        yield app, schema
    finally:
        app.dependency_overrides.clear()
        try:
            asgi.shutdown_lifespans()  # the app's lifespan, which schemathesis started and keeps
        finally:
            manager.close(cancel=True, timeout=30)


NON_FINITE = (math.nan, math.inf, -math.inf)


def with_non_finite(case, data) -> dict | None:
    """Sometimes a copy of the JSON body with NaN or +-Infinity in place of one field's value (or of its
    first item); None when the case keeps its body."""
    body = getattr(case, "body", None)
    if not isinstance(body, dict) or not body or not data.draw(st.booleans(), label="non-finite"):
        return None
    key = data.draw(st.sampled_from(sorted(body, key=str)), label="field")
    value = data.draw(st.sampled_from(NON_FINITE), label="value")
    body = dict(body)
    body[key] = [value, *body[key][1:]] if isinstance(body[key], list) and body[key] else value
    return body


def call_with_non_finite(app, case, body: dict):
    """Send the case with a body only Python's JSON writes (NaN, Infinity): the clients schemathesis uses refuse
    to; the answer must still be a documented 4xx in strict JSON, never a 5xx."""
    import json

    from fastapi.testclient import TestClient

    client = TestClient(app, base_url="http://testserver")
    r = client.request(case.method, case.formatted_path, params=case.query or None,
                       content=json.dumps(body, allow_nan=True),
                       headers={**AUTH, "Content-Type": "application/json"})
    assert r.status_code < 500, (case.method, case.formatted_path, body, r.text)

    def strict(c):
        raise AssertionError(f"non-JSON constant {c} in the answer: {r.text}")

    json.loads(r.text, parse_constant=strict)
    return r


CASES_PER_RUN = 400


def test_no_server_errors_nan_included(served):
    """Every non-stream operation exercised, none answers 5xx (NaN/Infinity in bodies included)."""
    app, schema = served
    seen: dict[str, set[int]] = {}
    nonfinite: list[tuple[str, int]] = []
    strategy = st.one_of(schema.as_strategy(GenerationMode.POSITIVE), schema.as_strategy(GenerationMode.NEGATIVE))

    @given(data=st.data())
    @settings(max_examples=CASES_PER_RUN, deadline=None, suppress_health_check=list(HealthCheck), database=None)
    def check(data):
        case = data.draw(strategy, label="case")
        odd = with_non_finite(case, data)
        response = call_with_non_finite(app, case, odd) if odd is not None else \
            case.call_and_validate(headers=AUTH, checks=CHECKS)
        seen.setdefault(case.operation.label, set()).add(response.status_code)
        if odd is not None:
            nonfinite.append((case.operation.label, response.status_code))

    check()
    # a few examples for each operation that random drawing may leave out
    for result in schema.get_all_operations():
        op = result.ok()
        if op.label not in seen:
            @given(case=op.as_strategy())
            @settings(max_examples=10, deadline=None, suppress_health_check=list(HealthCheck), database=None)
            def one(case):
                response = case.call_and_validate(headers=AUTH, checks=CHECKS)
                seen.setdefault(case.operation.label, set()).add(response.status_code)

            one()
    # random run ids almost never name the archived run "0": its operations get valid cases on it, so each
    # read of a run's rows answers 2xx at least once (a 5xx on real rows would go unseen otherwise)
    for result in schema.get_all_operations():
        op = result.ok()
        if "{run_id}" not in op.path:
            continue
        ids = {"run_id": "0", **({"eval_id": 0} if "{eval_id}" in op.path else {})}

        @given(case=op.as_strategy(path_parameters=ids))
        @settings(max_examples=10, deadline=None, suppress_health_check=list(HealthCheck), database=None)
        def on_run(case):
            response = case.call_and_validate(headers=AUTH, checks=CHECKS)
            seen.setdefault(case.operation.label, set()).add(response.status_code)

        on_run()
    assert len(seen) == 18, sorted(seen)  # every operation but the two event streams
    answered = {op for op, codes in seen.items() if any(200 <= c < 300 for c in codes)}
    # a generated config rarely passes every cross-field rule (creating a run and estimating one take the
    # same body), and run "0" is finished (cancel/resume: 409)
    assert set(seen) - answered <= {"POST /api/runs", "POST /api/estimate", "POST /api/runs/{run_id}/cancel",
                                    "POST /api/runs/{run_id}/resume"}, seen
    assert not any(code >= 500 for codes in seen.values() for code in codes), seen
    assert nonfinite and {code for _, code in nonfinite} <= {401, 404, 409, 413, 422, 429}, nonfinite
    print(f"schemathesis: {CASES_PER_RUN}+ cases, {len(nonfinite)} with NaN/Infinity in the body;",
          {op: sorted(codes) for op, codes in sorted(seen.items())})
