"""What each algorithm proposes, selects and trains over a few generations, with cheap fakes.

``record()`` runs every algorithm (and variant) to a small budget with a deterministic fake PPO
and a numpy rollout, and returns the runs' candidates and evaluations as plain JSON values.
``fixtures/trajectories.json`` holds what the code before the ask/tell redesign recorded
(commit ddf95e2, regenerate with ``python -m tests.evolution.trajectories``); the regression test
asserts today's code reproduces it exactly. Only public entry points are used (``run_search``,
``MemoryStore``, ``RunConfig``), so the same recorder ran on both codes.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from aiea_service.config import RunConfig
from aiea_service.evolution.memory_store import MemoryStore
from aiea_service.evolution.run import run_search
from tests.fakes import FakeEvaluator

FIXTURE = Path(__file__).parent / "fixtures" / "trajectories.json"

#: name -> RunConfig fields (on top of BASE); every algorithm, every variant, an audit, a failure
RUNS: dict[str, dict] = {
    "aiea": {"algorithm": "aiea"},
    "aiea-code": {"algorithm": "aiea", "variant": "code"},
    "aiea-noe": {"algorithm": "aiea-noe"},
    "aiea-noe-code": {"algorithm": "aiea-noe", "variant": "code"},
    "aieac": {"algorithm": "aieac"},
    "aieac-code": {"algorithm": "aieac", "variant": "code"},
    "aiea-audit": {"algorithm": "aiea", "audit": (2,)},
    "aiea-failed": {"algorithm": "aiea", "fail": (2, 6)},
    "ga": {"algorithm": "ga"},
    "ga-failed": {"algorithm": "ga", "fail": (1, 5)},
    "gac": {"algorithm": "gac"},
    "bo": {"algorithm": "bo"},
    "bo-mutants": {"algorithm": "bo", "variant": "mutants"},
    "rfea": {"algorithm": "rfea"},
    "rfea-audit": {"algorithm": "rfea", "audit": (1,)},
}
BASE = dict(task="Walker-v0", seed=5, pop_size=4, max_evals=14, ppo_updates=1, ppo_steps=16, eval_every=1)


def numpy_rollout(task, bodies, actions, on_short="stop", seeds=None):
    """The recorder's rollouts: a numpy formula of the body, the actions and the seed."""
    returns = [float(np.asarray(a).mean() * 3 + np.asarray(b).sum() / 40 + (s or 0) % 7 / 100)
               for b, a, s in zip(bodies, actions, seeds or [0] * len(bodies))]
    return SimpleNamespace(returns=np.array(returns), steps=np.array([len(a) for a in actions]))


def cheap_ppo(fail=(), crash_after: int | None = None) -> FakeEvaluator:
    """The fake PPO the recording was made with (an a* of 7 rows, numpy rollouts); ``crash_after``
    trainings: a KeyboardInterrupt (a killed run, for the resume test)."""
    return FakeEvaluator(steps=7, fail=fail, crash_after=crash_after, crash=KeyboardInterrupt, rollouts=numpy_rollout)


def config_of(name: str) -> tuple[RunConfig, set]:
    fields = dict(RUNS[name])
    fail = set(fields.pop("fail", ()))
    return RunConfig(**{**BASE, **fields}), fail


def _f(v) -> str | None:
    return None if v is None else float(v).hex()  # exact


def describe(store: MemoryStore, costs: bool = True) -> dict:
    """A run's rows as JSON values: every candidate of every generation, every training."""
    gens = {}
    for g, cands in sorted(store.candidates.items()):
        gens[str(g)] = {
            "candidates": [[c.candidate_id, c.generation, hashlib.sha1(c.body.tobytes()).hexdigest()[:16], c.origin,
                            c.parent_eval_id, c.parent2_eval_id, bool(c.selected), c.eval_id,
                            _f(c.score.score) if c.score is not None else None,
                            c.score.matched_eval_id if c.score is not None else None,
                            _f(c.predicted), _f(c.rf_score)] for c in cands],
        }
        if costs:
            gens[str(g)]["costs"] = {k: v for k, v in sorted(store.costs[g].items()) if k.endswith("env_steps")
                                     or k in ("pool", "gp_length", "gp_noise")}
    reals = [[k, c.candidate_id, r.status, _f(r.fitness)] for k, (c, r) in sorted(store.reals.items())]
    return {"generations": gens, "reals": reals, "audits": sorted(store.audits)}


def run(name: str) -> MemoryStore:
    config, fail = config_of(name)
    store = MemoryStore()
    run_search(config, store, cheap_ppo(fail), "r")
    return store


def record() -> dict:
    return {name: describe(run(name)) for name in RUNS}


if __name__ == "__main__":
    FIXTURE.write_text(json.dumps(record(), indent=None, separators=(",", ":")) + "\n")
    print(f"wrote {FIXTURE}")
