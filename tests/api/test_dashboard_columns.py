"""The dashboard's evaluations table shows a chosen subset of the API's fields under short labels; the
fields themselves come from the archive's row model (api.models.Evaluation), and its sort keys from the
API's schema at run time. A column the model no longer has fails here, not in a browser."""

from __future__ import annotations

import re
from pathlib import Path

from api.models import Evaluation

TABLE = Path(__file__).resolve().parents[2] / "api" / "static" / "views" / "run_evaluations.js"


def test_every_column_of_the_evaluations_table_is_a_field_of_the_row_model():
    text = TABLE.read_text()
    block = text[text.index("const COLUMNS = ["):text.index("];", text.index("const COLUMNS = ["))]
    keys = re.findall(r'\[\s*"([a-z_0-9]+)"\s*,', block)
    assert len(keys) >= 10, keys
    assert set(keys) <= set(Evaluation.model_fields), set(keys) - set(Evaluation.model_fields)


def test_the_table_keeps_no_sort_key_list_of_its_own():
    assert "new Set([" not in TABLE.read_text()  # sort keys: the `sort` enum of GET .../evaluations
