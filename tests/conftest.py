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


# One Ray instance for the whole test session (starting one costs seconds on this machine).
@pytest.fixture(scope="session")
def ray_session():
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        yield ray
        return
    env = {k: os.environ.pop(k) for k in ("RAY_ADDRESS",) if k in os.environ}  # never a stray cluster
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()
        os.environ.update(env)
