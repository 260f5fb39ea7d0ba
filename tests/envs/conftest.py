"""Shared bodies and helpers for the gymnasium / SB3 environment tests."""

import warnings
from contextlib import contextmanager

import numpy as np
import pytest

from aiea_service.body import random_body
from aiea_service.demo import demo_body

# Advice that EvoGym's float64 action box [0.6, 1.6] triggers by design in gymnasium's and SB3's checkers.
EXPECTED_WARNINGS = (
    r".*recommend using a symmetric and normalized space.*",
    r".*recommend you to use a symmetric and normalized Box action space.*",
    r"Your action space has dtype float64, we recommend using np.float32.*",
    r".*The environment aiea/\S+ is out of date",  # EvoGym's -v0/-v1 are different tasks (filtered on import too)
)


def bodies() -> dict[str, np.ndarray]:
    """Two bodies for every task: EvoGym's speed_bot and a random valid 5x5 body."""
    return {"speed_bot": demo_body("speed_bot"), "rand0": random_body(np.random.default_rng(0))}


@pytest.fixture(autouse=True)
def _version_advice_off():
    """pytest resets warning filters per test; re-apply the one ``aiea_service.envs`` installs."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=EXPECTED_WARNINGS[-1], category=DeprecationWarning)
        yield


@contextmanager
def strict_warnings():
    """Turn every warning except the expected action-box advice into an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for pattern in EXPECTED_WARNINGS:
            warnings.filterwarnings("ignore", message=pattern)
        yield
