"""Named run settings: ``quick`` for a first look, ``paper`` for the paper's (``aiea run --preset``, the launch form).

A preset fills only the fields the user left out. ``paper`` is the contract's default (docs/contracts.md:
population 20, the task's paper budget, PPO updates = the episode length); ``quick`` is small enough to
finish in minutes on a laptop and still shows the dashboard's every panel (one audited generation).
"""

from __future__ import annotations

RUN_PRESETS: dict[str, dict] = {
    "quick": {"pop_size": 8, "max_evals": 16, "ppo_updates": 20, "audit": (1,),
              "description": "a first look: population 8, 16 real evaluations of 20 PPO updates, generation 1 "
                             "audited (Kendall tau); a few minutes of CPU"},
    "paper": {"pop_size": 20, "max_evals": None, "ppo_updates": None, "audit": (),
              "description": "the paper's settings: population 20, the task's budget (100/150/200 real "
                             "evaluations), PPO updates = episode length (500 on Walker-v0); about an hour of "
                             "CPU on Walker-v0 with 2 cores"},
}
PRESET_FIELDS = ("pop_size", "max_evals", "ppo_updates", "audit")


def preset_fields(name: str) -> dict:
    """The RunConfig fields of preset ``name``; ValueError naming the presets if unknown."""
    if name not in RUN_PRESETS:
        raise ValueError(f"unknown preset {name!r}; presets: {', '.join(RUN_PRESETS)}")
    return {k: RUN_PRESETS[name][k] for k in PRESET_FIELDS}
