"""The API's evaluation fields derive from the archive's row model: names, types and descriptions."""

from aiea_service.archive.schema import COLUMNS
from api import queries
from api.models import EVALUATION_FIELDS, Evaluation

BY_NAME = {c.name: c for c in COLUMNS}


def test_evaluation_fields_are_archive_columns_with_their_docs_and_nullability():
    assert tuple(Evaluation.model_fields) == EVALUATION_FIELDS == queries.EVALUATION_FIELDS
    props = Evaluation.model_json_schema()["properties"]
    for name, field in Evaluation.model_fields.items():
        col = BY_NAME[name]
        if name != "error":  # the API words this one for its clients
            assert field.description == col.doc, name
        nullable = any(t.get("type") == "null" for t in props[name].get("anyOf", []))
        assert nullable == col.nullable, name
    assert props["kind"]["enum"] == ["real", "surrogate", "audit"]
    assert props["body"]["items"]["items"]["type"] == "integer"
    assert set(queries.SORT_KEYS) <= set(EVALUATION_FIELDS)


def test_an_evaluation_row_validates_as_the_api_serves_it():
    row = {"eval_id": None, "candidate_id": 3, "generation": 1, "kind": "surrogate", "origin": "mutation",
           "parent_eval_id": 0, "body": [[3, 3], [1, 1]], "status": "ok", "real_reward": None,
           "surrogate_reward": 1.5, "error_estimate": 0.25, "score": 1.75, "selected": False,
           "matched_eval_id": 0, "ppo_timesteps": None, "wall_s": None, "worker": None, "error": None,
           "created_at": "2025-01-02T03:04:05Z"}
    assert Evaluation.model_validate(row).model_dump(mode="json")["candidate_id"] == 3
    assert list(Evaluation.model_validate(row).model_dump()) == list(row)
