"""The action-inheritance surrogate of a whole generation: match, inherit, replay, correct (Alg. 1 lines 22-27).

score(c) = r̂_c + e_m, where r̂_c = F(s_c, â_c) is the open-loop replay of the inherited actions
on the candidate (Alg. 2 line 21, Eq. 5) and e_m the error estimate of its matched design (Eq. 7,
``error_estimation``), cached per matched design across generations.

Batching: all candidate replays of a generation are one ``rollout_fn`` call, and all error
replays of matched designs not yet in the cache are one more (none when every e_m is cached or
``with_error`` is off, as in AIEA-noE). The two are kept apart so a run can account surrogate
scoring and error estimation as separate phases.
"""

from __future__ import annotations

from collections.abc import MutableMapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..body import as_body
from .designs import EvaluatedDesign
from .error_estimation import ErrorEstimate, estimate_errors
from .inheritance import inherit_actions
from .matching import match_all
from .noise import COLUMN, PAPER, check_noise_variant
from .replay import RolloutFn, replay_batch


@dataclass(frozen=True)
class SurrogateScore:
    """Everything the archive keeps about one surrogate-scored candidate."""

    matched_eval_id: int
    distance: int  # Hamming distance to the matched design
    matched_fitness: float  # f_m (the authors' selection compares r̂ with it)
    inherited_columns: np.ndarray  # child columns copied from a*_m
    filled_columns: np.ndarray  # child columns filled with random actions
    actions: np.ndarray  # â_c, (T_m, l_c)
    r_hat: float  # F(s_c, â_c)
    error: float  # e_m (0 without error estimation)
    score: float  # r̂ + e, the selection metric


@dataclass
class GenerationScores:
    """Scores in candidate order, the error estimates computed in this call, and the cost of each phase."""

    scores: list[SurrogateScore]
    new_errors: dict[int, ErrorEstimate] = field(default_factory=dict)
    rollout_calls: int = 0
    candidate_env_steps: int = 0
    candidate_wall_s: float = 0.0
    candidate_cpu_s: float = 0.0
    error_env_steps: int = 0
    error_wall_s: float = 0.0
    error_cpu_s: float = 0.0


def score_generation(task: str, candidates: Sequence[object], designs: Sequence[EvaluatedDesign],
                     rng: np.random.Generator, error_cache: MutableMapping[int, ErrorEstimate] | None = None, *,
                     variant: str = PAPER, with_error: bool = True, rollout_fn: RolloutFn | None = None,
                     on_short: str = "stop", seed: int | None = 0, error_rng=None,
                     error_reading: str = COLUMN) -> GenerationScores:
    """Surrogate scores of all candidates of a generation against the really evaluated ``designs``.

    :param error_cache: e_m by eval_id; estimates computed here are added to it (pass the run's
        cache to compute each e_m once per run; None = a throw-away cache).
    :param variant: ``paper`` (U(0.6, 1.6) fill and perturbation, replayed reference) or ``code``
        (the authors' clipped U(-1.6, 1.6), f_m reference, F_j > f_m/3 filter).
    :param with_error: False gives AIEA-noE (e = 0, no error replays).
    :param rollout_fn: batched rollout (default ``aiea_service.tasks.rollout.rollout``).
    :param on_short: how a matrix shorter than the episode ends (``stop``: the paper's).
    :param seed: seed of the reset-time draws (tasks that draw at reset) of replays whose design has
        no ``reset_seed`` (archives before it was stored); None = the rollout's default. A candidate's
        inherited matrix resets with its matched design's ``reset_seed``, so it meets the same drop
        position or goal sequence the matched a* was recorded against.
    :param error_rng: optional ``eval_id -> Generator`` for the error perturbations (each
        matched design's own stream); default: ``rng``.
    :param error_reading: Eq. 7's a*_m + r_j, ``column`` (replaced) or ``additive`` (noise added).

    Random draws, in order: the fill columns of each candidate (candidate order), then the
    perturbations of each uncached matched design (ascending eval_id; from ``error_rng`` if given).
    """
    check_noise_variant(variant)
    bodies = [as_body(c) for c in candidates]
    if error_cache is None:
        error_cache = {}
    if not bodies:
        return GenerationScores([])
    matches = match_all(bodies, designs)
    inherited = [inherit_actions(b, m.design.body, m.design.actions, rng, variant) for b, m in zip(bodies, matches)]

    todo: list[EvaluatedDesign] = []
    if with_error:
        seen: dict[int, EvaluatedDesign] = {}
        for m in matches:
            cached = error_cache.get(m.eval_id)
            if cached is not None and (cached.variant, cached.reading) != (variant, error_reading):
                raise ValueError(f"cached error estimate of design {m.eval_id} is variant {cached.variant!r} "
                                 f"reading {cached.reading!r}, asked for {variant!r} {error_reading!r}: "
                                 "use one cache per variant and reading")
            if cached is None:
                seen.setdefault(m.eval_id, m.design)
        todo = [seen[k] for k in sorted(seen)]
    errors = estimate_errors(task, todo, error_rng or rng, variant, rollout_fn, on_short, seed, error_reading)
    error_cache.update(errors.estimates)

    cand = replay_batch(rollout_fn, task, bodies, [h.actions for h in inherited], on_short=on_short, seed=seed,
                        seeds=[m.design.reset_seed for m in matches])
    scores = []
    for m, h, r_hat in zip(matches, inherited, cand.returns):
        e = error_cache[m.eval_id].error if with_error else 0.0
        scores.append(SurrogateScore(m.eval_id, m.distance, m.design.fitness, h.inherited, h.filled, h.actions,
                                     float(r_hat), float(e), float(r_hat) + float(e)))
    return GenerationScores(scores, errors.estimates, rollout_calls=1 + (1 if todo else 0),
                            candidate_env_steps=cand.env_steps, candidate_wall_s=cand.wall_s,
                            candidate_cpu_s=cand.cpu_s, error_env_steps=errors.env_steps,
                            error_wall_s=errors.wall_s, error_cpu_s=errors.cpu_s)
