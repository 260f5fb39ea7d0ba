"""The algorithms a run can use, in one table: everything else derives its list from here.

``RunConfig``'s allowed ``algorithm`` and ``variant`` values, the CLI's ``--algorithm`` help,
the study's surrogate set and labels, the accuracy report's action-inheritance set and
``GET /api/algorithms`` (which the dashboard reads) all come from :data:`ALGORITHMS`.

Each entry's ``ask``/``tell`` are its module's (``aiea``, ``ga``, ``bo``, ``rfea``); ``params``
builds that module's frozen ``Params`` from a RunConfig and the evaluator's batched rollout, and
``init`` is its empty ``State``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from . import aiea, bo, ga, rfea
from .replay import RolloutFn

if TYPE_CHECKING:  # the config module imports this one
    from ..config import RunConfig

PAPER_CODE = ("paper", "code")  # GA and RFEA accept "code" and ignore it: the authors' code differs in AIEA only


@dataclass(frozen=True)
class Algorithm:
    name: str  # RunConfig.algorithm, the CLI's --algorithm, run ids, REST
    label: str  # as the paper and the study report write it
    ask: Callable[..., Any]  # (state, params, rng) -> (Proposal, state)
    tell: Callable[..., Any]  # (state, params, Generation) -> state
    init: Callable[[], Any]  # the empty State
    params: Callable[[RunConfig, RolloutFn], Any]  # this run's Params
    uses_surrogate: bool  # ranks candidates with a model (audits measure it)
    keeps_population: bool  # an explicit population (survivors + children) instead of the top N
    scored_by_inheritance: bool  # the model is action inheritance (the AIEA family)
    variants: tuple[str, ...]  # RunConfig.variant values it has, the default first
    summary: str  # one line for help texts and the dashboard


def _aiea(**switches) -> Callable[[RunConfig, RolloutFn], aiea.Params]:
    def params(config: RunConfig, rollout: RolloutFn) -> aiea.Params:
        return aiea.Params(config.task, config.pop_size, config.budget(), config.seed, rollout, config.variant,
                           error_reading=getattr(config, "error_reading", "column"), **switches)
    return params


def _ga(use_crossover: bool) -> Callable[[RunConfig, RolloutFn], ga.Params]:
    return lambda config, rollout: ga.Params(config.pop_size, config.budget(), use_crossover)


def _aiea_entry(name: str, label: str, summary: str, **switches) -> Algorithm:
    return Algorithm(name, label, aiea.ask, aiea.tell, aiea.State, _aiea(**switches), uses_surrogate=True,
                     keeps_population=False, scored_by_inheritance=True, variants=PAPER_CODE, summary=summary)


def _ga_entry(name: str, label: str, summary: str, use_crossover: bool) -> Algorithm:
    return Algorithm(name, label, ga.ask, ga.tell, ga.State, _ga(use_crossover), uses_surrogate=False,
                     keeps_population=True, scored_by_inheritance=False, variants=PAPER_CODE, summary=summary)


ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    _aiea_entry("aiea", "AIEA", "action-inheritance surrogate with error estimation (the paper's)"),
    _aiea_entry("aiea-noe", "AIEA-noE", "AIEA without error estimation (the Fig. 5-6 ablation)", with_error=False),
    _aiea_entry("aieac", "AIEAC", "AIEA whose O1 children come from crossover", use_crossover=True),
    _ga_entry("ga", "GA", "EvoGym's genetic algorithm (mutation)", use_crossover=False),
    _ga_entry("gac", "GAC", "EvoGym's GA with uniform crossover", use_crossover=True),
    Algorithm("bo", "BO", bo.ask, bo.tell, bo.State,
              lambda config, rollout: bo.Params(config.pop_size, config.budget(), config.variant),
              uses_surrogate=True, keeps_population=False, scored_by_inheritance=False,
              variants=("paper", "mutants"), summary="Bayesian optimisation, a Hamming-kernel GP with batch Thompson"
              " sampling"),
    Algorithm("rfea", "RFEA", rfea.ask, rfea.tell, rfea.State,
              lambda config, rollout: rfea.Params(config.pop_size, config.budget()),
              uses_surrogate=True, keeps_population=True, scored_by_inheritance=False, variants=PAPER_CODE,
              summary="GA whose children are picked by a random forest"),
)}

NAMES: tuple[str, ...] = tuple(ALGORITHMS)
#: every RunConfig.variant value, in first-seen order (paper, code, mutants)
VARIANTS: tuple[str, ...] = tuple(dict.fromkeys(v for a in ALGORITHMS.values() for v in a.variants))


def names(flag: str | None = None) -> tuple[str, ...]:
    """The algorithm names, all of them or those whose boolean attribute ``flag`` is true."""
    return tuple(a.name for a in ALGORITHMS.values() if flag is None or getattr(a, flag))


def check_variant(algorithm: str, variant: str) -> None:
    """Refuse a variant the algorithm does not have (e.g. ``mutants`` for AIEA) before anything runs."""
    variants = ALGORITHMS[algorithm].variants
    if variant not in variants:
        raise ValueError(f"algorithm {algorithm!r} has no variant {variant!r} (it has {' | '.join(variants)})")
