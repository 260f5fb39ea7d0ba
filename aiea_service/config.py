"""RunConfig: the one typed tree of a run's settings (CLI flags, study fields, REST body, manifest).

The top level holds the contract's names, which match the ``aiea run`` flags (docs/contracts.md):
task, algorithm, seed, pop_size, max_evals, ppo_updates, ... The learner's hyperparameters nest
under ``ppo`` (:class:`~aiea_service.control.ppo_config.PPOHyper`: ``--ppo-learning-rate``, a
study's ``ppo:`` block, the REST body's ``"ppo": {...}``). Every default is defined once, here or
in ppo_config. The manifest stores :meth:`RunConfig.resolved` (every field, task defaults filled
in) and a resume reads it back with :func:`stored_config`, so a default changed in code later
never changes what a stored run trains.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from .control.ppo_config import DEFAULT_ENGINE, DEFAULT_FLAVOR, DEFAULT_ROLLOUT, Engine, Flavor, PPOHyper, Rollout
from .evolution import registry

RESERVED_RUN_IDS = ("reports",)  # folders of the archive root that are not runs

# Upper bounds of one run, in one place (CLI flags, REST bodies and study specs all build a RunConfig).
# The paper's largest settings: population 20, budgets of 100-200 trainings, PPO updates = episode
# length (at most 1000 steps); each bound leaves a wide margin above them while keeping one request
# from asking for days of CPU or more memory than a worker has. Checked before pydantic's own `le`
# (which the OpenAPI schema shows) so the 422 says why.
LIMITS: dict[str, tuple[int, str]] = {
    "seed": (2**32 - 1, "seeds are unsigned 32-bit (numpy's SeedSequence range)"),
    "pop_size": (1000, "50x the paper's population of 20"),
    "max_evals": (100_000, "500x the paper's largest budget of 200 trainings"),
    "ppo_updates": (100_000, "100x the longest episode (1000 steps), the paper's largest setting"),
    "ppo_steps": (8192, "64x EvoGym's 128 steps per update; one update's rollout buffer stays under ~1 GiB"),
    "eval_every": (100_000, "at most ppo_updates' own bound"),
}
AUDIT_MAX = 1000  # audited generations (each trains a whole population off budget)


class RunConfig(BaseModel):
    """A run. ``None`` means the paper's default for the task (budget, PPO updates)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    task: str = Field(description="EvoGym task id, e.g. Walker-v0")
    algorithm: registry.AlgorithmName = Field("aiea", description="a name of the algorithm registry (GET /api/algorithms)")
    seed: int = Field(0, ge=0, le=LIMITS["seed"][0], description="run seed; every evaluation derives its own")
    pop_size: int = Field(20, ge=2, le=LIMITS["pop_size"][0], description="population per generation (the paper's)")
    max_evals: int | None = Field(None, ge=1, le=LIMITS["max_evals"][0],
                                  description="budget of real (PPO) evaluations; default: the task's paper budget "
                                              "(100/150/200 by difficulty)")
    ppo_updates: int | None = Field(None, ge=1, le=LIMITS["ppo_updates"][0],
                                    description="PPO updates per training; default: the task's episode length")
    ppo_envs: int = Field(1, ge=1, le=64, description="parallel copies of the body per training")
    ppo_steps: int = Field(128, ge=2, le=LIMITS["ppo_steps"][0],
                           description="steps per env per PPO update (EvoGym's 128)")
    eval_every: int = Field(50, ge=1, le=LIMITS["eval_every"][0],
                            description="PPO updates between deterministic evaluation episodes")
    variant: registry.VariantName = Field("paper", description="one of the algorithm's variants (GET /api/algorithms): "
                                                             "paper | code (AIEA: the authors' released code) | mutants (BO)")
    audit: tuple[int, ...] = Field((), max_length=AUDIT_MAX,
                                   description="generations whose every candidate is also trained, off budget")
    ppo_engine: Engine = Field(
        DEFAULT_ENGINE, description="PPO learner: batched (a generation's bodies trained together) or sb3 (one by one); "
                           "a stored config without it was made with sb3 (see stored_config)")
    ppo_rollout: Rollout = Field(
        DEFAULT_ROLLOUT, description="batched engine's rollout collection: kernel (the whole rollout in one simulator "
                              "launch, where the task has an in-kernel form; numpy elsewhere) or numpy (a Python "
                              "step loop); a stored config without it was made with numpy (see stored_config)")
    ppo_flavor: Flavor = Field(
        DEFAULT_FLAVOR, description="the batched learner's PPO: sb3 (SB3 2.x's loss and init) or evogym (EvoGym 1.0's "
                           "a2c-ppo-acktr port: docs/ppo-flavors.md); a stored config without it is sb3")
    error_reading: Literal["column", "additive"] = Field(
        "column", description="Eq. 7's a*_m + r_j: column (column j replaced by random actions, the authors' "
                              "code) or additive (random numbers added to column j, as the paper writes it); "
                              "a stored config without it is column")
    ppo: PPOHyper = Field(default_factory=PPOHyper,
                          description="the learner's hyperparameters (EvoGym 1.0's defaults); a stored config "
                                      "without them was trained with STORED_DEFAULTS['ppo']")
    run_id: str | None = Field(None, description="the run's folder name; default: task-algorithm-seed-time-random")

    @field_validator(*LIMITS, mode="before")
    @classmethod
    def _within_limits(cls, v, info: ValidationInfo):
        limit, why = LIMITS[info.field_name]
        n = int(v) if isinstance(v, str) and v.strip().isdigit() else v  # a CLI flag's text, as pydantic reads it
        if isinstance(n, int | float) and not isinstance(n, bool) and n > limit:
            raise ValueError(f"{info.field_name} is at most {limit} ({why})")
        return v

    @field_validator("run_id")
    @classmethod
    def _not_reserved(cls, v: str | None) -> str | None:
        if v is not None and v.lower() in RESERVED_RUN_IDS:
            raise ValueError(f"run id {v!r} is reserved (the archive's {v.lower()}/ folder)")
        return v

    @field_validator("task")
    @classmethod
    def _known_task(cls, v: str) -> str:
        from .tasks import get_task

        try:
            get_task(v)
        except KeyError as exc:
            raise ValueError(str(exc)) from None
        return v

    @field_validator("variant")
    @classmethod
    def _variant_of_algorithm(cls, v: str, info) -> str:
        if "algorithm" in info.data:  # else the algorithm's own error is reported
            registry.check_variant(info.data["algorithm"], v)
        return v

    @field_validator("audit")
    @classmethod
    def _audit_generations(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if any(g < 1 or g > LIMITS["max_evals"][0] for g in v):
            raise ValueError("audit generations start at 1 (generation 0 is the random initial population) "
                             f"and are at most {LIMITS['max_evals'][0]}")
        return tuple(sorted(set(v)))

    @model_validator(mode="after")
    def _flavor_of_engine(self) -> RunConfig:
        if self.ppo_flavor != "sb3" and self.ppo_engine != "batched":
            raise ValueError(f"ppo_flavor {self.ppo_flavor!r} needs ppo_engine 'batched' "
                             "(the sb3 engine is SB3's own PPO, which has only the sb3 flavour)")
        return self

    @model_validator(mode="after")
    def _minibatches_divide(self) -> RunConfig:
        if (self.ppo_envs * self.ppo_steps) % self.ppo.n_minibatches:
            raise ValueError(f"ppo_envs x ppo_steps ({self.ppo_envs * self.ppo_steps}) must be divisible by "
                             f"ppo.n_minibatches ({self.ppo.n_minibatches})")
        return self

    @model_validator(mode="after")
    def _budget_fits(self) -> RunConfig:
        if self.budget() < self.pop_size:
            raise ValueError(f"max_evals ({self.budget()}) must be at least pop_size ({self.pop_size}): "
                             "the initial population is evaluated for real")
        return self

    def budget(self) -> int:
        from .tasks import get_task

        return self.max_evals if self.max_evals is not None else get_task(self.task).budget

    def updates(self) -> int:
        from .tasks import get_task

        return self.ppo_updates if self.ppo_updates is not None else get_task(self.task).max_steps

    def resolved(self) -> RunConfig:
        """This config with the task's defaults filled in (budget, PPO updates): what the manifest
        stores, so a later change of a task's default never changes a stored run."""
        return self.model_copy(update={"max_evals": self.budget(), "ppo_updates": self.updates()})

    def ppo_settings(self):
        """What the learner reads (every field from this tree: nothing from PPOSettings' own defaults)."""
        from .control.ppo import PPOSettings

        return PPOSettings(updates=self.updates(), n_envs=self.ppo_envs, n_steps=self.ppo_steps,
                           eval_every=min(self.eval_every, self.updates()), engine=self.ppo_engine,
                           rollout=self.ppo_rollout, flavor=self.ppo_flavor, **self.ppo.model_dump())


# What a stored config's missing field means: the setting the run was made with, written out
# here as values (never as a reference to today's defaults), so a resumed old run trains as it
# did. A field added to RunConfig or to PPOHyper later adds its old behaviour here; a changed
# default needs nothing here, as every manifest written since stores every field.
STORED_DEFAULTS: dict = {
    "ppo_engine": "sb3", "ppo_rollout": "numpy", "ppo_flavor": "sb3", "error_reading": "column",
    # The learner's settings before manifests stored them (PPOSettings' defaults of those versions).
    "ppo": {"n_epochs": 4, "n_minibatches": 4, "learning_rate": 2.5e-4, "clip_range": 0.1, "clip_range_vf": 0.1,
            "gamma": 0.99, "gae_lambda": 0.95, "ent_coef": 0.01, "vf_coef": 0.5, "max_grad_norm": 0.5,
            "hidden": (64, 64), "normalize_obs": True, "normalize_reward": True, "clip_obs": 10.0,
            "torch_threads": 1, "fast_collect": True, "fused_adam": True},
}


def stored_config(config: dict) -> RunConfig:
    """The RunConfig of a stored (manifest) config, old ones included (``STORED_DEFAULTS``)."""
    ppo = {**STORED_DEFAULTS["ppo"], **(config.get("ppo") or {})}
    return RunConfig(**{**STORED_DEFAULTS, **config, "ppo": ppo})
