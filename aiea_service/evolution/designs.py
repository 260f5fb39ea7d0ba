"""A really evaluated design as the surrogate sees it: body, optimised actions a*, real fitness.

The surrogate (matching, inheritance, error estimation) needs nothing else from the archive, so
this small record keeps those modules independent of how runs are stored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import actuator_count, as_body


@dataclass(frozen=True, eq=False)
class EvaluatedDesign:
    """One successful real evaluation.

    :param eval_id: the run's evaluation id (unique; lower = evaluated earlier; the matching tie-break).
    :param body: the valid body.
    :param actions: a*, the (T, l) action matrix in env space and env actuator order (row-major
        over the body), one column per actuator.
    :param fitness: the real (PPO-reported) reward f_m.
    :param reset_seed: seed of the reset-time draws of the episode a* was recorded in (Catcher-v0,
        BidirectionalWalker-v0); every replay of a* (error estimation, inheritance) resets with it.
        None: unknown (archives before it was stored); replays then use the caller's default seed.
    """

    eval_id: int
    body: np.ndarray
    actions: np.ndarray
    fitness: float
    reset_seed: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.eval_id, bool) or int(self.eval_id) != self.eval_id:
            raise ValueError(f"eval_id must be an integer, got {self.eval_id!r}")
        body = as_body(self.body)
        acts = np.array(self.actions, dtype=np.float64)
        n = actuator_count(body)
        if acts.ndim != 2 or acts.shape[1] != n or len(acts) == 0:
            raise ValueError(f"design {self.eval_id}: a* has shape {acts.shape}, its body needs (T >= 1, {n})")
        if not np.all(np.isfinite(acts)):
            raise ValueError(f"design {self.eval_id}: a* contains NaN or inf")
        fitness = float(self.fitness)
        if not np.isfinite(fitness):
            raise ValueError(f"design {self.eval_id}: fitness must be finite, got {self.fitness!r}")
        body.flags.writeable = False
        acts.flags.writeable = False
        object.__setattr__(self, "eval_id", int(self.eval_id))
        object.__setattr__(self, "body", body)
        object.__setattr__(self, "actions", acts)
        object.__setattr__(self, "fitness", fitness)

    @property
    def n_actuators(self) -> int:
        return int(self.actions.shape[1])
