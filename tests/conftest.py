import json
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
FIXTURES = Path(__file__).parent / "fixtures"
EVOGYM = FIXTURES / "evogym"


def evogym_cases() -> list[str]:
    return sorted(p.name for p in EVOGYM.glob("*.npz"))


def load_case(name: str) -> dict:
    with np.load(EVOGYM / name, allow_pickle=False) as d:
        return {k: d[k] for k in d.files}


@pytest.fixture(scope="session")
def envelope() -> dict:
    path = EVOGYM / "envelope.json"
    return json.loads(path.read_text())["cases"] if path.exists() else {}
