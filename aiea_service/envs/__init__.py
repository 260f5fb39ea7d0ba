"""Gymnasium and Stable-Baselines3 environments over the batched simulator.

``import aiea_service.envs`` registers every task of ``aiea_service.tasks.TASKS`` with
gymnasium under the namespace ``aiea``::

    import gymnasium, aiea_service.envs
    env = gymnasium.make("aiea/Walker-v0", body=body)        # TimeLimit(max_steps) applied
    env = gymnasium.make("aiea_service.envs:aiea/Walker-v0", body=body)   # no import needed

(Gymnasium 1.x removed the ``gymnasium.envs`` entry-point plugin group of gym 0.2x, so
an installed package cannot register itself without being imported; the
``"module:env-id"`` form above makes ``gymnasium.make`` do that import.)

``BatchedVecEnv`` (n copies of one body in one TaskBatch, an SB3 ``VecEnv``) is imported
lazily so that the gymnasium side does not pull in torch.
"""

from __future__ import annotations

import warnings

import gymnasium

from ..tasks import TASKS
from .gym_env import EvoGymEnv, make_spaces

NAMESPACE = "aiea"
ENTRY_POINT = "aiea_service.envs.gym_env:EvoGymEnv"

__all__ = ["NAMESPACE", "BatchedVecEnv", "EvoGymEnv", "env_id", "make_spaces", "register_envs"]


def env_id(task_id: str) -> str:
    """gymnasium id of an EvoGym task: ``Walker-v0`` -> ``aiea/Walker-v0``."""
    return f"{NAMESPACE}/{task_id}"


def register_envs() -> list[str]:
    """Register every task in ``TASKS`` (idempotent); return the gymnasium ids."""
    ids = []
    for task_id, spec in TASKS.items():
        gid = env_id(task_id)
        if gid not in gymnasium.registry:
            gymnasium.register(id=gid, entry_point=ENTRY_POINT, max_episode_steps=spec.max_steps,
                               kwargs={"task": task_id}, nondeterministic=False)
        ids.append(gid)
    return ids


register_envs()

# EvoGym's -v0/-v1 (Carrier, Pusher, ObstacleTraverser, Balancer, ...) are different tasks, not
# versions of one: silence gymnasium's "aiea/X-v0 is out of date, consider v1" at make().
warnings.filterwarnings("ignore", message=rf".*The environment {NAMESPACE}/\S+ is out of date", category=DeprecationWarning)


def __getattr__(name: str):
    if name == "BatchedVecEnv":
        from .vec_env import BatchedVecEnv

        return BatchedVecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
