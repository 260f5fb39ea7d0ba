import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
FIXTURES = Path(__file__).parent / "fixtures"
EVOGYM = FIXTURES / "evogym"
ROOT = Path(__file__).resolve().parents[1]

# Both simulator layouts are compiled once, in a process of their own that exits cleanly (Taichi
# writes its offline cache only then; Ray workers never do), before any test runs. Otherwise
# every Ray worker of every test compiles them again, inside that test's time budget: with the
# lanes as the default, a fresh machine's browser test missed its deadline that way. With a
# warm cache this costs a few seconds. AIEA_TEST_NO_WARMUP=1 skips it.
WARMUP = """
from aiea_service import bench
bench.bench_sim(batch=8, steps=1, layout="simd")
bench.bench_sim(batch=1, steps=1, layout="packed")
"""


def pytest_sessionstart(session) -> None:
    if os.environ.get("AIEA_TEST_NO_WARMUP") == "1":
        return
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-c", WARMUP], cwd=ROOT, capture_output=True, text=True, timeout=1800)
    if r.returncode != 0:
        raise pytest.UsageError(f"compiling the simulator kernels failed:\n{r.stderr[-3000:]}")
    took = time.monotonic() - t0
    if took > 30:
        print(f"\nsimulator kernels compiled before the tests in {took:.0f} s (Taichi's offline cache keeps them)")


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
