"""One evolutionary run, generation by generation, persisted as it goes and resumable: the one
loop for every algorithm of the registry (``registry.py``).

  generation 0: N unique random bodies, all trained for real (Algorithm 1, lines 1-8);
  then until the budget of real evaluations is used (line 9):
    ask   the algorithm proposes candidates and marks the ones to train (AIEA scores them with
          the surrogate inside its ``ask``);
    write every candidate to the run's store;
    train the selected ones (the evaluator; each real row stored as its training ends);
    tell  the algorithm folds the trainings into its state.

Resume is the same ``tell`` folded over the stored generations; the interrupted generation is
then asked again from its own random stream (seed, generation), so it is proposed exactly as
before, and trainings already stored are not repeated.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from .evaluator import Evaluator, RealRequest, RealResult, eval_seed
from .registry import Algorithm, check_variant, get
from .state import Candidate, Generation, History, Proposal, Proposer, RealDesign, generation_rng

AUDIT_IDS = 1_000_000_000  # audit evaluations: eval_id = AUDIT_IDS + candidate_id, off the budget's ids


@dataclass
class RunOutcome:
    """How ``run_search`` ended (the manifest's ``summary``; the REST listing is api's RunSummary)."""

    run_id: str
    status: str
    evals_used: int
    budget: int
    generations: int  # the next generation's number; -1 where rebuilt from the archive alone
    best_reward: float | None
    best_eval_id: int | None


@runtime_checkable
class Store(Protocol):
    """Where a run's rows go (``runs.ArchiveStore``: the Parquet archive; ``MemoryStore``: memory)."""

    def candidates_written(self, generation: int) -> bool: ...
    def write_candidates(self, generation: int, candidates: list[Candidate], costs: dict) -> None: ...
    def write_real(self, candidate: Candidate, result: RealResult, seconds: dict) -> None: ...
    def load(self) -> tuple[list[Candidate], list[RealDesign]]: ...
    def write_audit(self, candidate: Candidate, result: RealResult) -> None: ...
    def audited(self) -> set[int]: ...


def initial_population(state: History, n: int, rng) -> Proposal:
    """Generation 0: N new random bodies, every one selected (Algorithm 1, line 1)."""
    new = Proposer(state)
    return Proposal(tuple(new.candidate(new.index.new_random(rng), "init", None, selected=True) for _ in range(n)))


def resumed_state(algorithm: Algorithm, params: Any, candidates: list[Candidate], reals: list[RealDesign]):
    """The state after the stored generations: ``tell`` folded over them in order."""
    by_gen: dict[int, list[Candidate]] = {}
    for c in candidates:
        by_gen.setdefault(c.generation, []).append(c)
    state = algorithm.init()
    for g in sorted(by_gen):
        trained = tuple(d for d in reals if d.generation == g)
        state = algorithm.tell(state, params, Generation(g, tuple(by_gen[g]), trained))
    return state


def run_search(config, store: Store, evaluator: Evaluator, run_id: str,
               on_progress: Callable[[dict], None] | None = None, should_stop: Callable[[], bool] | None = None,
               ) -> RunOutcome:
    """Run (or resume) ``config`` (a RunConfig) to its budget of real evaluations."""
    algorithm = get(config.algorithm)
    check_variant(config.algorithm, config.variant)
    params = algorithm.params(config, evaluator.rollout)
    budget, n = config.budget(), config.pop_size
    settings = config.ppo_settings()
    candidates, reals = store.load()
    # Resume from the start of the last stored generation: its proposals are redrawn
    # identically from its own stream, and its stored trainings are reused, not repeated.
    last = max([c.generation for c in candidates], default=0)
    state = resumed_state(algorithm, params, [c for c in candidates if c.generation < last],
                   [d for d in reals if d.generation < last])
    stored = {d.eval_id: d for d in reals if d.generation == last}
    generation = last

    while generation == 0 or state.n_evals < budget:
        rng = generation_rng(config.seed, generation)
        # ALGO LOGIC: propose (and, for AIEA, score and select)
        if generation == 0:
            proposal, asked = initial_population(state, n, rng), state
        else:
            proposal, asked = algorithm.ask(state, params, rng)
        # the selected ones get the next budget ids, in proposal order
        ids = itertools.count(state.n_evals)
        cands = tuple(dataclasses.replace(c, eval_id=next(ids)) if c.selected else c for c in proposal.candidates)
        audited = generation in getattr(config, "audit", ()) and generation > 0
        if audited and algorithm.audit_extras is not None:  # e.g. AIEA's: Fig. 13's forest, Eq. 7's readings
            cands = algorithm.audit_extras(state, params, cands, generation)
        if not store.candidates_written(generation):
            store.write_candidates(generation, list(cands), dict(proposal.costs))
        selected = [c for c in cands if c.selected]
        if not selected and state.n_evals < budget:  # would loop for ever without spending budget
            raise RuntimeError(f"{config.algorithm} proposed no candidate to train in generation {generation} "
                               f"({state.n_evals}/{budget} evaluations used)")
        # ALGO LOGIC: train the selected ones for real (Algorithm 1, line 30)
        by_eval = {c.eval_id: c for c in selected}
        requests = [RealRequest(c.eval_id, config.task, c.body, eval_seed(config.seed, c.eval_id), settings)
                    for c in selected if c.eval_id not in stored]

        def keep(result, generation=generation, by_eval=by_eval) -> None:  # stored as each training ends
            with_reset_seed(result, config.seed)
            store.write_real(by_eval[result.eval_id], result, {})
            if on_progress:
                on_progress({"event": "evaluation", "generation": generation, "eval_id": result.eval_id,
                             "status": result.status, "fitness": result.fitness})

        results = {r.eval_id: r for r in evaluator.evaluate(requests, progress=keep)}
        if audited:
            audit_generation(config, store, evaluator, list(cands), settings, generation)
        trained = tuple(stored[c.eval_id] if c.eval_id in stored else real_design(c, results[c.eval_id], config.seed)
                        for c in selected)
        stored = {}
        # ALGO LOGIC: the algorithm learns the outcome
        state = algorithm.tell(asked, params, Generation(generation, cands, trained))
        best = state.best()
        if on_progress:
            on_progress({"event": "generation", "generation": generation, "evals_used": state.n_evals,
                         "budget": budget, "best_reward": best.fitness if best else None})
        generation += 1
        if should_stop is not None and should_stop() and state.n_evals < budget:
            return outcome(run_id, "cancelled", state, budget, generation)
    return outcome(run_id, "completed", state, budget, generation)


def real_design(c: Candidate, r: RealResult, run_seed: int) -> RealDesign:
    return RealDesign(r.eval_id, c.candidate_id, c.generation, c.body, c.origin, r.status, r.fitness, r.actions,
                      with_reset_seed(r, run_seed).reset_seed)


def audit_generation(config, store: Store, evaluator: Evaluator, candidates: list[Candidate], settings,
                     generation: int) -> None:
    """Train every candidate of the generation off budget (rows kind ``audit``, never parents),
    so the surrogate's ranking can be judged against the truth (Kendall tau, survivors' rank)."""
    done = store.audited()
    by_id = {AUDIT_IDS + c.candidate_id: c for c in candidates}
    reqs = [RealRequest(i, config.task, c.body, eval_seed(config.seed, i), settings)
            for i, c in by_id.items() if i not in done]
    evaluator.evaluate(reqs, progress=lambda r: store.write_audit(by_id[r.eval_id], with_reset_seed(r, config.seed)))


def with_reset_seed(result, run_seed: int):
    """``result`` with the reset seed of its a* episode filled in when the evaluator left it out:
    ``train_body`` resets its evaluation episodes with the training seed, ``eval_seed(run, eval_id)``."""
    if result.status == "ok" and getattr(result, "reset_seed", None) is None:
        result.reset_seed = eval_seed(run_seed, result.eval_id)
    return result


def outcome(run_id: str, status: str, state: History, budget: int, generations: int) -> RunOutcome:
    b = state.best()
    return RunOutcome(run_id, status, state.n_evals, budget, generations,
                      b.fitness if b else None, b.eval_id if b else None)
