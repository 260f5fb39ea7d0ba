"""Error estimation (paper Eq. 7): how much a matched design m loses when one actuator goes random.

Paper (default), with l_m columns and r_j the perturbation of column j only:

    e_m = (l_m * F(s_m, a*_m) - sum_j F(s_m, a*_m + r_j)) / l_m  =  mean_j [F(s_m, a*_m) - F_j]

Here a*_m + r_j means column j of a*_m replaced by i.i.d. U(0.6, 1.6) draws (r_j = u - a*_m[:, j],
as the issue fixes it), and F(s_m, a*_m) is a replay of a*_m, not the PPO-reported reward.
**Sign:** e_m > 0 when perturbing hurts (the usual case); the surrogate score is r̂_c + e_m, so the
correction raises candidates whose inherited actions are partly random by how much randomness
costs their matched design. e_m is a property of m alone, so it is computed once per matched design
and cached by eval_id.

``variant="code"`` (docs/authors-code.md §4): column j replaced by clip(U(-1.6, 1.6)) draws; the
reference is the PPO-reported fitness f_m (no baseline replay); only columns with F_j > f_m / 3
are kept (the authors' filter, inverted in meaning when f_m < 0, kept as they wrote it); e_m is the
mean of f_m - F_j over the kept columns, or 0 when none is kept.

``reading`` (``RunConfig.error_reading``, noise.py): ``column`` replaces column j as above;
``additive`` takes a*_m + r_j literally, zero-centred noise added to column j (clipped to the
env's range). Both draw the same numbers from a stream, so one design's two estimates differ
only by the reading.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..body import ACTION_HIGH, ACTION_LOW
from .designs import EvaluatedDesign
from .noise import ADDITIVE, CODE, COLUMN, PAPER, additive_noise, check_noise_variant, check_reading, random_actions
from .replay import RolloutFn, replay_batch


@dataclass(frozen=True)
class ErrorEstimate:
    """e_m of one matched design and the replays it came from."""

    eval_id: int
    variant: str
    error: float  # e_m, added to r̂ of every candidate matched to this design
    reference: float  # F(s_m, a*_m) replayed (paper) or the PPO-reported f_m (code)
    column_returns: np.ndarray  # (l_m,) F_j, column j perturbed
    kept: np.ndarray  # (l_m,) bool: columns in the mean (all in the paper variant)
    reading: str = COLUMN  # Eq. 7's a*_m + r_j: column replaced (column) or noise added (additive)


def perturbed_actions(actions: np.ndarray, rng: np.random.Generator, variant: str = PAPER,
                      reading: str = COLUMN) -> list[np.ndarray]:
    """a*_m + r_j for j = 0..l_m-1 (one (T,) draw per column, in order): column j replaced by
    random actions (``column``) or random numbers added to it (``additive``)."""
    check_noise_variant(variant)
    check_reading(reading)
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim != 2 or a.size == 0:
        raise ValueError(f"a* must be a non-empty 2-D (T, l) matrix, got shape {a.shape}")
    out = []
    for j in range(a.shape[1]):
        p = a.copy()
        if reading == ADDITIVE:
            p[:, j] = np.clip(a[:, j] + additive_noise(rng, (len(a),), variant), ACTION_LOW, ACTION_HIGH)
        else:
            p[:, j] = random_actions(rng, (len(a),), variant)
        out.append(p)
    return out


def error_replays(design: EvaluatedDesign, rng: np.random.Generator, variant: str = PAPER,
                  reading: str = COLUMN) -> list[np.ndarray]:
    """The action matrices to replay on s_m: [a*_m] + perturbed (paper) or perturbed only (code)."""
    perturbed = perturbed_actions(design.actions, rng, variant, reading)
    return [np.array(design.actions)] + perturbed if variant == PAPER else perturbed


def error_from_returns(design: EvaluatedDesign, returns: Sequence[float], variant: str = PAPER,
                       reading: str = COLUMN) -> ErrorEstimate:
    """e_m from the returns of ``error_replays(design, ...)`` (in the same order)."""
    check_noise_variant(variant)
    r = np.asarray(returns, dtype=np.float64)
    l_m = design.n_actuators
    expected = l_m + 1 if variant == PAPER else l_m
    if r.shape != (expected,):
        raise ValueError(f"design {design.eval_id}: expected {expected} replay returns, got shape {r.shape}")
    if variant == PAPER:
        reference, f_j = float(r[0]), r[1:]
        kept = np.ones(l_m, dtype=bool)
        error = float((l_m * reference - f_j.sum()) / l_m)  # Eq. 7 as written
    else:
        reference, f_j = design.fitness, r
        kept = f_j > reference / 3.0
        error = float(np.mean(reference - f_j[kept])) if kept.any() else 0.0
    return ErrorEstimate(design.eval_id, variant, error, reference, f_j.copy(), kept, reading)


@dataclass(frozen=True)
class ErrorBatch:
    """Error estimates of several designs from one batched replay call."""

    estimates: dict[int, ErrorEstimate]
    env_steps: int
    wall_s: float
    cpu_s: float
    replays: int


def estimate_errors(task: str, designs: Sequence[EvaluatedDesign],
                    rng: np.random.Generator | Callable[[int], np.random.Generator],
                    variant: str = PAPER, rollout_fn: RolloutFn | None = None, on_short: str = "stop",
                    seed: int | None = 0, reading: str = COLUMN) -> ErrorBatch:
    """e_m of every design in one ``rollout_fn`` call (none when ``designs`` is empty).

    Perturbations are drawn design by design in the order given, columns in order, from
    ``rng`` or, when ``rng`` is a function, from ``rng(eval_id)`` — a stream of each design's
    own, which makes e_m a pure function of the design (a resumed run recomputes it exactly).
    Every replay of design m resets with m's ``reset_seed`` (the seed its a* was recorded with);
    ``seed`` only for designs that have none (archives before it was stored).
    """
    check_noise_variant(variant)
    ids = [d.eval_id for d in designs]
    if len(set(ids)) != len(ids):
        raise ValueError("designs must have distinct eval_ids")
    if not designs:
        return ErrorBatch({}, 0, 0.0, 0.0, 0)
    bodies, actions, spans, seeds = [], [], [], []
    for d in designs:
        mats = error_replays(d, rng(d.eval_id) if callable(rng) else rng, variant, reading)
        spans.append((len(actions), len(actions) + len(mats)))
        bodies += [d.body] * len(mats)
        actions += mats
        seeds += [d.reset_seed] * len(mats)
    batch = replay_batch(rollout_fn, task, bodies, actions, on_short=on_short, seed=seed, seeds=seeds)
    estimates = {d.eval_id: error_from_returns(d, batch.returns[a:b], variant, reading)
                 for d, (a, b) in zip(designs, spans)}
    return ErrorBatch(estimates, batch.env_steps, batch.wall_s, batch.cpu_s, len(actions))


__all__ = ["ADDITIVE", "CODE", "COLUMN", "PAPER", "ErrorBatch", "ErrorEstimate", "error_from_returns", "error_replays",
           "estimate_errors", "perturbed_actions"]
