"""Ray layer fixtures (the session-wide Ray instance is in tests/conftest.py)."""

import os

import numpy as np
import pytest

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


@pytest.fixture(scope="session")
def tiny_settings():
    from aiea_service.control.ppo import PPOSettings

    return PPOSettings(updates=1, n_steps=16, eval_every=1, engine="sb3")


@pytest.fixture(scope="session")
def rollout_case():
    """16 random bodies with action matrices of mixed lengths (some beyond the episode)."""
    from aiea_service.body import actuator_count, random_body

    rng = np.random.default_rng(5)
    bodies = [random_body(rng) for _ in range(16)]
    actions = [rng.uniform(0.6, 1.6, size=(int(rng.integers(20, 400)), actuator_count(b))) for b in bodies]
    return "Walker-v0", bodies, actions


@pytest.fixture(scope="session")
def local_rollout(rollout_case):
    from aiea_service.tasks.rollout import rollout

    task, bodies, actions = rollout_case
    return {mode: rollout(task, bodies, actions, on_short=mode) for mode in ("stop", "hold")}


@pytest.fixture(scope="session")
def pool(ray_session):
    from workers.sim_pool import SimPool

    p = SimPool(2, num_cpus=0.25)
    p.wait_ready(timeout=120)
    yield p
    p.close()
