"""The PPO part of a run's settings tree: one definition of every learner setting and its default.

``RunConfig.ppo`` is a :class:`PPOHyper`; :class:`~aiea_service.control.ppo.PPOSettings` (the
learner's runtime view) takes its defaults from here, and so do the CLI's ``--ppo-*`` flags, a
study file's ``ppo:`` block and the REST body's ``ppo`` object (all read the model's fields).
The engine, rollout and flavour defaults are here too, once, for RunConfig and PPOSettings alike.

Defaults follow the EvoGym 1.0 release the AIEA paper used (docs/evogym-physics.md §11).
A run's manifest stores the whole tree, resolved, so a default changed here later never changes
what a stored run trains on resume (``config.STORED_DEFAULTS`` holds what a manifest written
before a setting existed was trained with).

This module imports only pydantic, so the settings are read without torch or Taichi.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

PPO_ENGINES = ("batched", "sb3")
PPO_ROLLOUTS = ("kernel", "numpy")
PPO_FLAVORS = ("sb3", "evogym")

Engine = Literal["batched", "sb3"]
Rollout = Literal["kernel", "numpy"]
Flavor = Literal["sb3", "evogym"]

# Who trains and how, for a new run and for a PPOSettings made without them.
DEFAULT_ENGINE: Engine = "batched"  # a generation's bodies in one batched learner (docs/ppo.md)
DEFAULT_ROLLOUT: Rollout = "kernel"  # the whole rollout in one simulator launch where the task has it
DEFAULT_FLAVOR: Flavor = "sb3"  # SB3 2.x's loss and init (docs/ppo-flavors.md: the paper presets' choice)


class PPOHyper(BaseModel):
    """The learner's hyperparameters (EvoGym 1.0's PPO settings; both engines read them)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    n_epochs: int = Field(4, ge=1, le=100, description="passes over each rollout per PPO update")
    n_minibatches: int = Field(4, ge=1, le=4096,
                               description="minibatches per epoch; envs x steps must be divisible by it")
    learning_rate: float = Field(2.5e-4, gt=0, le=1.0, description="Adam's step size (eps 1e-5, as EvoGym)")
    clip_range: float = Field(0.1, gt=0, le=10.0, description="PPO's policy ratio clip")
    clip_range_vf: float | None = Field(0.1, gt=0, le=1e6,
                                        description="value clip (EvoGym clips with the same 0.1); null: none")
    gamma: float = Field(0.99, ge=0, le=1, description="discount")
    gae_lambda: float = Field(0.95, ge=0, le=1, description="GAE's lambda")
    ent_coef: float = Field(0.01, ge=0, le=100, description="entropy bonus weight")
    vf_coef: float = Field(0.5, ge=0, le=100, description="value loss weight")
    max_grad_norm: float = Field(0.5, gt=0, le=1e6, description="gradient norm clip")
    hidden: tuple[int, ...] = Field((64, 64), min_length=1, max_length=8,
                                    description="hidden layer widths of the actor and of the critic (tanh)")
    normalize_obs: bool = Field(True, description="running observation normalisation (VecNormalize)")
    normalize_reward: bool = Field(True, description="running return normalisation of the rewards")
    clip_obs: float = Field(10.0, gt=0, le=1e6, description="normalised observations are clipped to +-this")
    torch_threads: int = Field(1, ge=1, le=256, description="torch threads of a training process")
    fast_collect: bool = Field(True, description="sb3 engine: the numpy-policy rollout collection (its own "
                                                 "random stream); false: SB3's own collection")
    fused_adam: bool = Field(True, description="torch's fused CPU Adam (the same update rule in one kernel)")

    @field_validator("hidden")
    @classmethod
    def _widths(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if any(w < 1 or w > 4096 for w in v):
            raise ValueError("hidden layer widths are between 1 and 4096")
        return v


# The hyperparameters a run's learner reads, by name (PPOSettings has each as a field).
HYPER_FIELDS: tuple[str, ...] = tuple(PPOHyper.model_fields)

