"""Shared test helpers: hand-made bodies, designs and a fake batched rollout."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from aiea_service.body import actuator_count
from aiea_service.evolution.designs import EvaluatedDesign

# A hand-made matched design m and candidate c (the shape of the paper's Fig. 4b).
# m's actuators, row-major = a*_m columns: (1,0)=3 c0, (1,2)=4 c1, (1,4)=3 c2, (3,0)=4 c3,
# (3,4)=4 c4, (4,0)=4 c5, (4,4)=3 c6.
BODY_M = np.array([[1, 1, 1, 1, 1],
                   [3, 1, 4, 1, 3],
                   [1, 2, 2, 2, 1],
                   [4, 0, 0, 0, 4],
                   [4, 0, 0, 0, 3]], dtype=np.int8)
# c's actuators: (0,2)=3 new -> fill; (1,0)=3 same -> m0; (1,2)=3 vs m's 4 -> fill; (3,0)=4 -> m3;
# (3,4)=4 -> m4; (4,0)=3 vs m's 4 -> fill; (4,4)=3 -> m6.  (1,4) lost its actuator.
BODY_C = np.array([[1, 1, 3, 1, 1],
                   [3, 1, 3, 1, 1],
                   [1, 2, 2, 2, 1],
                   [4, 0, 0, 0, 4],
                   [3, 0, 0, 0, 3]], dtype=np.int8)
SOURCE_C_FROM_M = [-1, 0, -1, 3, 4, -1, 6]


def design(eval_id: int, body, fitness: float = 1.0, T: int = 4, actions=None) -> EvaluatedDesign:
    body = np.asarray(body, dtype=np.int8)
    if actions is None:
        l = actuator_count(body)
        actions = 0.6 + 0.01 * np.arange(T)[:, None] + 0.1 * np.arange(l)[None, :]
    return EvaluatedDesign(eval_id, body, actions, fitness)


class FakeRollout:
    """A batched rollout stand-in: return = fn(body, actions); records every call."""

    def __init__(self, fn):
        self.fn = fn
        self.calls: list[dict] = []

    def __call__(self, task, bodies, actions, on_short="stop", seeds=None):
        self.calls.append({"task": task, "n": len(bodies), "bodies": [np.array(b) for b in bodies],
                           "actions": [np.array(a) for a in actions], "on_short": on_short, "seeds": seeds})
        returns = np.array([self.fn(np.asarray(b), np.asarray(a)) for b, a in zip(bodies, actions)], dtype=float)
        return SimpleNamespace(returns=returns, steps=np.array([len(a) for a in actions]))
