"""The row model: one declaration of the columns, from which the Arrow schema, the store's rows and
the API's fields derive; the files it describes are byte for byte those of before."""

import hashlib
from datetime import UTC, datetime

import numpy as np
import pyarrow.parquet as pq
import pytest

from aiea_service.archive import (
    COLUMN_NAMES,
    EVALUATION_SCHEMA,
    AuditRow,
    EvaluationRow,
    RealRow,
    SchemaError,
    SurrogateRow,
    build_table,
    columns,
)
from aiea_service.archive.rows import ROW_MODELS
from aiea_service.archive.schema import _READABLE, COLUMNS
from tests.archive.helpers import real_row, surrogate_row

# sha256 of the serialized Arrow schema of each version, as the hand-written column table produced them
# (names, types, nullability, order, descriptions and version metadata): a changed byte fails here
SCHEMA_SHA256 = {1: "d9cf8d759fde9f83bc60b267cabda87ed121022f3a9551d52b512bc23dcd7632",
                 2: "382911c84c30dcd2c59bdae91584003c9176a81a62366256b2d42d8c1051b9de",
                 3: "fbea535c37386250e48f03420d03a551afe35a66f895d0a3a0a63eda7700fcda"}


def test_schemas_are_byte_for_byte_unchanged():
    assert set(_READABLE) == set(SCHEMA_SHA256)
    for version, schema in _READABLE.items():
        assert hashlib.sha256(schema.serialize().to_pybytes()).hexdigest() == SCHEMA_SHA256[version], version
    assert len(_READABLE[1]) == 37 and len(_READABLE[2]) == 39 and len(EVALUATION_SCHEMA) == 41
    assert [f.name for f in EVALUATION_SCHEMA] == list(COLUMN_NAMES) == list(EvaluationRow.model_fields)


def test_columns_come_from_the_model():
    for col in COLUMNS:
        field = EvaluationRow.model_fields[col.name]
        assert EVALUATION_SCHEMA.field(col.name).nullable == col.nullable
        assert EVALUATION_SCHEMA.field(col.name).metadata[b"description"] == col.doc.encode()
        if not col.nullable and col.name != "created_at":  # created_at: filled with now when left out
            assert field.is_required(), col.name
    assert {n for n, c in zip(COLUMN_NAMES, COLUMNS) if not c.nullable} == \
        {"run_id", "candidate_id", "generation", "kind", "origin", "body", "body_hash", "status", "created_at"}
    assert set(ROW_MODELS) == {"real", "surrogate", "audit"}
    assert columns("eval_id", "body") == ["eval_id", "body"]
    with pytest.raises(KeyError, match="reward"):
        columns("eval_id", "reward")


def _fields(row: dict) -> dict:
    return {k: v for k, v in row.items() if k != "kind"} | {"run_id": "run-1"}


def test_kind_models_check_their_rules_in_the_archive_words():
    real = RealRow.of(**_fields(real_row(0)))
    assert real.kind == "real" and real.actions.dtype == np.float32 and real.key() == ("eval_id", 0)
    assert real.created_at.tzinfo is not None
    audit = AuditRow.of(**_fields(real_row(1)))
    assert audit.kind == "audit" and audit.key() == ("eval_id", 1)
    sur = SurrogateRow.of(**_fields(surrogate_row(2)))
    assert sur.kind == "surrogate" and sur.key() == ("candidate_id", sur.candidate_id)
    with pytest.raises(SchemaError, match=r"column 'actions' must be null on a surrogate row"):
        SurrogateRow.of(**_fields(surrogate_row(2)) | {"actions": real.actions})
    with pytest.raises(SchemaError, match=r"column 'eval_id' is required on a real row"):
        RealRow.of(**_fields(real_row(3)) | {"eval_id": None})
    with pytest.raises(SchemaError, match=r"column 'generation' must be an integer, got 1.5"):
        AuditRow.of(**_fields(real_row(4)) | {"generation": 1.5})
    with pytest.raises(SchemaError, match=r"column 'seed' must be an integer, got True"):
        RealRow.of(**_fields(real_row(4)) | {"seed": True})
    with pytest.raises(SchemaError, match="'actions' has 30 columns"):
        RealRow.of(**_fields(real_row(4)) | {"actions": np.ones((3, 30))})
    with pytest.raises(Exception, match="frozen"):
        real.generation = 3


def test_models_and_dicts_write_the_same_file(writer, tmp_path):
    now = datetime(2025, 1, 2, tzinfo=UTC)
    dicts = [real_row(0, created_at=now), surrogate_row(1, created_at=now)]
    models = [RealRow.of(**_fields(dicts[0])), SurrogateRow.of(**_fields(dicts[1]))]
    assert build_table(models, "run-1").equals(build_table(dicts, "run-1"), check_metadata=True)
    with pytest.raises(SchemaError, match="this archive writes run 'other'"):
        build_table(models, "other")
    with pytest.raises(SchemaError, match="'eval_id' repeats row 0"):
        build_table([models[0], models[0]], "run-1")
    res = writer.write_evaluations(models)
    stored = pq.read_schema(res.path)
    assert stored.equals(EVALUATION_SCHEMA) and stored.metadata == EVALUATION_SCHEMA.metadata
    assert writer.reader().eval_ids() == {0}
