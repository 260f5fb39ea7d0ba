"""The lane layout's tests (tests/sim/simd_cases.py), run in a fresh process.

Why a process of their own: Taichi lets only the thread that first initialised it add fields
(the lane layout's scratch), and in the full suite that thread can be an API test's worker
thread; a real process (CLI, Ray worker) initialises and simulates on its main thread, as the
cases' own process does.
"""

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # a pytest subprocess (a fresh Taichi runtime)

CASES = Path(__file__).with_name("simd_cases.py")


def test_lane_layout_cases_in_a_fresh_process():
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(CASES)],
                          capture_output=True, text=True, timeout=1800, cwd=CASES.parents[2])
    tail = (proc.stdout + proc.stderr)[-4000:]
    assert proc.returncode == 0, tail
    assert " passed" in proc.stdout and "failed" not in proc.stdout, tail
