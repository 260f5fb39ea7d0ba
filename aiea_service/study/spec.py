"""A study: tasks x algorithms x seeds with shared settings, from a YAML/JSON file or a preset.

Every member is an ordinary run whose id is derived from the study name, task, algorithm and
seed (``<study>--<task>--<algorithm>--s<seed>``, lower case), so a study finds its members in
the archive again, and ``aiea runs``/the dashboard show them like any other run.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from pydantic.fields import FieldInfo

from ..config import RunConfig
from ..control.ppo_config import Engine, Flavor, PPOHyper, Rollout
from ..evolution.registry import AlgorithmName as Algorithm
from ..evolution.registry import names


def paper_tasks() -> tuple[str, ...]:
    """The paper's 31 tasks (Tables I-III: easy, medium, hard; Traverser-v0 left out, its footnote 1)."""
    from ..tasks import TASKS

    order = {"easy": 0, "medium": 1, "hard": 2}
    tasks = [t for t in TASKS.values() if t.id != "Traverser-v0"]
    return tuple(t.id for t in sorted(tasks, key=lambda t: order[t.difficulty]))


def _run_field(name: str, optional: bool = False) -> FieldInfo:
    """RunConfig's field ``name`` for a study spec (optional: None, i.e. RunConfig's default)."""
    info = copy.copy(RunConfig.model_fields[name])
    if optional:
        info.default, info.default_factory = None, None
        info.description = f"{info.description}; None: RunConfig's default"
    return info


# The settings a study passes to each member as they are (the rest: task, algorithm, seed, audit, run id).
RUN_FIELDS = ("pop_size", "max_evals", "ppo_updates", "ppo_envs", "ppo_steps", "eval_every", "ppo_engine",
              "ppo_rollout", "ppo_flavor", "error_reading", "ppo")


class StudySpec(BaseModel):
    """What to run and compare. Budget/PPO fields left ``None`` take the task's paper defaults."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(description="study name; prefixes its members' run ids")
    tasks: tuple[str, ...] = Field(min_length=1)
    algorithms: tuple[Algorithm, ...] = Field(min_length=1)
    seeds: tuple[int, ...] = Field(min_length=1)
    baseline: Algorithm = Field("aiea", description="compared against every other algorithm (Wilcoxon, Table IV)")
    target: Algorithm = Field("ga", description="evaluations-to-target: evaluations to reach this one's final mean")
    # A member's run settings: RunConfig's own fields (type, bounds, default, description), so a
    # study file spells them as a run does; None in the optional ones means RunConfig's default.
    pop_size: int = _run_field("pop_size")
    max_evals: int | None = _run_field("max_evals")
    ppo_updates: int | None = _run_field("ppo_updates")
    ppo_envs: int = _run_field("ppo_envs")
    ppo_steps: int = _run_field("ppo_steps")
    eval_every: int = _run_field("eval_every")
    ppo_engine: Engine | None = _run_field("ppo_engine", optional=True)
    ppo_rollout: Rollout | None = _run_field("ppo_rollout", optional=True)
    ppo_flavor: Flavor | None = _run_field("ppo_flavor", optional=True)
    error_reading: Literal["column", "additive"] | None = _run_field("error_reading", optional=True)
    ppo: PPOHyper | None = _run_field("ppo", optional=True)
    algorithm_seeds: dict[Algorithm, tuple[int, ...]] = Field(
        default_factory=dict, description="seeds of an algorithm that runs on fewer than all of `seeds` (a subset)")
    audit: tuple[int, ...] = Field((), description="generations whose every candidate is also trained (tau, ranks); "
                                   "surrogate algorithms only (GA has nothing to measure)")
    audit_seeds: dict[Algorithm, tuple[int, ...]] | None = Field(
        None, description="audited members: algorithm -> seeds (None: every surrogate member)")
    concurrent: int = Field(2, ge=1, description="members run at once")
    notes: str = ""

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}", v):
            raise ValueError("a study name is 1-64 letters, digits, '_', '.', '-', starting with a letter or digit")
        return v

    @field_validator("tasks")
    @classmethod
    def _tasks(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        from ..tasks import get_task

        for t in v:
            try:
                get_task(t)
            except KeyError as exc:
                raise ValueError(str(exc).strip("'\"")) from None
        return tuple(dict.fromkeys(v))

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if any(s < 0 for s in v):
            raise ValueError("seeds are >= 0")
        return tuple(dict.fromkeys(v))

    @model_validator(mode="after")
    def _seed_subsets(self) -> StudySpec:
        for what, table in (("algorithm_seeds", self.algorithm_seeds), ("audit_seeds", self.audit_seeds or {})):
            for a, seeds in table.items():
                if a not in self.algorithms:
                    raise ValueError(f"{what}: {a} is not one of the study's algorithms")
                extra = sorted(set(seeds) - set(self.seeds_of(a) if what == "audit_seeds" else self.seeds))
                if extra:
                    raise ValueError(f"{what}: {a} seeds {extra} are not among its seeds")
        return self

    @model_validator(mode="after")
    def _members_valid(self) -> StudySpec:
        for t in self.tasks:  # surface a bad shared setting (e.g. budget < population) once, up front
            self.config(t, self.algorithms[0], self.seeds[0])
        return self

    def seeds_of(self, algorithm: str) -> tuple[int, ...]:
        """The seeds ``algorithm`` runs on (``seeds`` unless ``algorithm_seeds`` names a subset)."""
        own = self.algorithm_seeds.get(algorithm)
        return self.seeds if own is None else tuple(s for s in self.seeds if s in own)

    def audited(self, algorithm: str, seed: int) -> bool:
        if algorithm not in names("uses_surrogate") or not self.audit:  # audits measure a model: none, nothing
            return False
        return self.audit_seeds is None or seed in self.audit_seeds.get(algorithm, ())

    def config(self, task: str, algorithm: str, seed: int) -> RunConfig:
        given = {k: v for k in RUN_FIELDS if (v := getattr(self, k)) is not None}  # None: RunConfig's default
        return RunConfig(task=task, algorithm=algorithm, seed=seed, audit=self.audit if self.audited(algorithm, seed)
                         else (), run_id=member_id(self.name, task, algorithm, seed), **given)

    def members(self, seeds: tuple[int, ...] | None = None) -> list[RunConfig]:
        """Every run of the grid, task-major (so each task's comparison completes early); ``seeds``:
        only the members of those seeds (a shard)."""
        return [self.config(t, a, s) for t in self.tasks for s in self.seeds for a in self.algorithms
                if s in self.seeds_of(a) and (seeds is None or s in seeds)]


def config_differences(stored: dict, config: RunConfig) -> list[str]:
    """Fields where a member's stored config differs from what the study gives for it now."""
    from ..config import stored_config

    want, have = config.resolved().model_dump(mode="json"), stored_config(stored).resolved().model_dump(mode="json")
    return sorted(k for k, v in want.items() if have.get(k) != v)


def member_id(study: str, task: str, algorithm: str, seed: int) -> str:
    return f"{study}--{task}--{algorithm}--s{seed}".lower()


# The batched learner's PPO for the paper presets. docs/ppo-flavors.md: on 8 Walker-v0 bodies x 3
# seeds x 500 updates the flavours were indistinguishable (evogym higher on 11 of 24 pairs,
# signed-rank p = 0.66), so sb3, the learner of every earlier result here, stays.
PAPER_PPO_FLAVOR = "sb3"

PRESETS: dict[str, dict] = {
    # The paper's settings (Section IV-A): population 20, budgets 100/150/200 by difficulty,
    # PPO updates = episode length, 5 seeds, its 31 tasks, GA/BO/RFEA/AIEA (+ AIEA-noE, Fig. 5).
    "paper": dict(name="paper", tasks=None,  # filled by paper_tasks() on load
                  algorithms=("aiea", "ga", "bo", "rfea", "aiea-noe"), seeds=(0, 1, 2, 3, 4), pop_size=20,
                  concurrent=4),
    # Under an hour on a 2-core machine: 2 tasks, 4 algorithms, 3 seeds; population 8, 24 real
    # evaluations (8 initial + 16 chosen), 32 PPO updates of 128 steps per training (the paper: one
    # update per episode step, e.g. 500), and one audit generation (generation 1) for the surrogate's tau.
    "small": dict(name="small", tasks=("Walker-v0", "Carrier-v0"), algorithms=("aiea", "ga", "rfea", "aiea-noe"),
                  seeds=(0, 1, 2), pop_size=8, max_evals=24, ppo_updates=32, eval_every=32, audit=(1,),
                  concurrent=2,
                  notes="reduced: population 8 (paper 20), 24 real evaluations (paper 100), 32 PPO updates of "
                        "128 steps per training (paper: 500), 3 seeds (paper 5), 2 tasks (paper 31); audits of "
                        "generation 1 (every candidate also trained, off budget) for the surrogate's accuracy"),
    # The largest study of the paper's headline easy task this 2-vCPU machine finishes in about
    # 2.5 h: `aiea study estimate walker6 --update-cost 0.026,0.133 --overhead-s 0.25 --cores 1`
    # gives ~2.2 CPU-hours (docs/studies.md). The paper's population and budget; 6 seeds (6 paired
    # seeds in one direction: Wilcoxon p = 0.03125); 64 PPO updates (the paper: 500); RFEA left out
    # (it would add ~0.55 CPU-hours); generation 1 audited (AIEA vs the forest on the same candidates).
    "walker6": dict(name="walker6", tasks=("Walker-v0",), algorithms=("aiea", "ga", "aiea-noe"),
                    seeds=(0, 1, 2, 3, 4, 5), pop_size=20, max_evals=100, ppo_updates=64, eval_every=64, audit=(1,),
                    concurrent=2,
                    notes="reduced: 64 PPO updates of 128 steps per training (paper: 500), one task (paper 31), "
                          "no BO or RFEA; the paper's population 20 and 100 real evaluations; 6 seeds (paper 5); "
                          "generation 1 audited (every candidate also trained, off budget)"),
    # Issue 28: the paper's claim in its own regime. Walker-v0 at the paper's exact settings, AIEA and
    # GA on 16 seeds (about what an effect of the paper's size needs), AIEA-noE on 8; generations 1
    # and 6 audited on AIEA seeds 0-3 (inheritance, both Eq. 7 readings and the forest on the same
    # candidates). Run in shards of seeds (`aiea study run paper-walker16 --seeds 0-3`), each
    # exported into docs/studies/paper-walker16/data/ when it finishes. The PPO flavour is
    # docs/ppo-flavors.md's choice, fixed before the first shard.
    "paper-walker16": dict(name="paper-walker16", tasks=("Walker-v0",), algorithms=("aiea", "ga", "aiea-noe"),
                           seeds=tuple(range(16)), algorithm_seeds={"aiea-noe": tuple(range(8))},
                           pop_size=20, max_evals=100, ppo_updates=500, eval_every=50, audit=(1, 6),
                           audit_seeds={"aiea": (0, 1, 2, 3)}, ppo_engine="batched", ppo_flavor=PAPER_PPO_FLAVOR,
                           concurrent=2,
                           notes="the paper's settings for Walker-v0 (population 20, 100 real evaluations, 500 PPO "
                                 "updates of 128 steps, evaluations every 50 updates); AIEA and GA seeds 0-15, "
                                 "AIEA-noE seeds 0-7; generations 1 and 6 audited on AIEA seeds 0-3"),
    # Walker-v0 at the paper's exact settings (population 20, 100 evaluations, 500 updates of 128
    # steps, evaluations every 50 updates), AIEA vs GA, 6 seeds: the full-scale estimate's unit.
    "paper-walker": dict(name="paper-walker", tasks=("Walker-v0",), algorithms=("aiea", "ga"),
                         seeds=(0, 1, 2, 3, 4, 5), pop_size=20, max_evals=100, ppo_updates=500, eval_every=50,
                         concurrent=12),
}


# Fields a preset's notes may describe; `name` and `concurrent` change no number of the study.
_NOTELESS = ("name", "concurrent", "notes")


def _from_preset(base: str, data: dict) -> dict:
    """A study file's fields over its preset's. The preset's notes describe the preset's numbers
    (seeds, budget, PPO updates...): when the file changes any of them and gives no notes of its
    own, the notes say so instead of quoting numbers the Settings table contradicts."""
    preset = dict(PRESETS[base])
    def norm(v):  # a YAML list is the preset's tuple
        if isinstance(v, list | tuple):
            return tuple(norm(x) for x in v)
        if isinstance(v, dict):
            return {k: norm(x) for k, x in v.items()}
        return v

    changed = sorted(k for k, v in data.items() if k not in _NOTELESS and norm(preset.get(k)) != norm(v))
    out = preset | data
    if changed and "notes" not in data and preset.get("notes"):
        out["notes"] = (f"preset {base} with {', '.join(changed)} changed by the study file (the Settings table "
                        "above is what ran; the preset's own notes described its settings, not these)")
    return out


def load_study(source: str | Path, **overrides) -> StudySpec:
    """A preset name (``PRESETS``) or a YAML/JSON file; ``overrides`` replace fields."""
    text = str(source)
    if text in PRESETS:
        data = dict(PRESETS[text])
    else:
        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"no study file {path} (and not a preset: {', '.join(PRESETS)})")
        raw = path.read_text()
        try:
            if path.suffix == ".json":
                data = json.loads(raw)
            else:
                import yaml

                data = yaml.safe_load(raw)
        except Exception as exc:
            raise ValueError(f"{path}: cannot parse: {exc}") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path}: a study file holds a mapping (name, tasks, algorithms, seeds, ...)")
        if "preset" in data:  # a file may start from a preset and change a few fields
            base = data.pop("preset")
            if base not in PRESETS:
                raise ValueError(f"{path}: unknown preset {base!r}; use one of {', '.join(PRESETS)}")
            data = _from_preset(base, data)
    data |= {k: v for k, v in overrides.items() if v is not None}
    if data.get("tasks") is None:
        data["tasks"] = paper_tasks()
    return StudySpec(**data)

