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

# Both simulator layouts are compiled before any test runs, for 1 Taichi thread (Ray workers) and
# for all CPUs (in-process tests), by kernel_cache's clean-exiting children (Taichi writes its
# offline cache only then; Ray workers never do, and the cache key includes the thread count).
# Otherwise the first test to meet the lanes pays their cold compile, about a minute, inside its
# own time budget. Each process would also do this on its own (BatchSimulator calls
# kernel_cache.ensure_compiled); here the two thread counts compile in parallel, and the time is
# reported once. With a warm cache it costs about a second. AIEA_TEST_NO_WARMUP=1 skips it.


def pytest_sessionstart(session) -> None:
    if os.environ.get("AIEA_TEST_NO_WARMUP") == "1":
        return
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "aiea_service.sim.warmup", "--threads", "1", str(os.cpu_count() or 1)],
                       cwd=ROOT, capture_output=True, text=True, timeout=1800)
    if r.returncode != 0:
        raise pytest.UsageError(f"compiling the simulator kernels failed:\n{(r.stdout + r.stderr)[-3000:]}")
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
