"""The algorithms a run can use, in one table: everything else asks this table, never a name.

``RunConfig``'s allowed ``algorithm`` and ``variant`` values, the CLI's ``--algorithm`` help,
the study's surrogate set and labels, the cost estimate's generation sizes, the accuracy
audit's scores, the report's labels and colours and ``GET /api/algorithms`` (which the dashboard
reads) all come from :data:`ALGORITHMS`, read when they are needed, so an algorithm added with
:func:`register` is everywhere at once.

Each entry's ``ask``/``tell``/``plan`` are its module's (``aiea``, ``ga``, ``bo``, ``rfea``);
``params`` builds that module's frozen ``Params`` from a RunConfig and the evaluator's batched
rollout, and ``init`` is its empty ``State``. Adding an algorithm is a module with those
functions plus one :class:`Algorithm` entry (docs/algorithms.md, "Adding an algorithm").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, Protocol

from pydantic import AfterValidator, Field

from . import aiea, bo, ga, noise, rfea
from .replay import RolloutFn
from .state import Candidate, GenerationPlan, History


class RunSettings(Protocol):
    """What an entry's ``params`` reads of a run's settings (``config.RunConfig`` has it). A protocol,
    not RunConfig itself: the config module imports this one, and this one needs no import back."""

    task: str
    seed: int
    pop_size: int
    variant: str
    error_reading: str

    def budget(self) -> int: ...

PAPER_CODE = noise.VARIANTS  # GA and RFEA accept "code" and ignore it: the authors' code differs in AIEA only

# What an algorithm's own candidate score is, so the accuracy audit knows which of its columns
# (evolution/accuracy.py: tau_inheritance, tau_rf) the run's own tau also is.
INHERITANCE = "inheritance"  # action inheritance, r-hat + e (the AIEA family)
FOREST = "forest"  # RFEA's random forest
GP = "gp"  # BO's Gaussian-process posterior mean


@dataclass(frozen=True)
class Algorithm:
    name: str  # RunConfig.algorithm, the CLI's --algorithm, run ids, REST (lower case)
    label: str  # as the paper and the study report write it
    ask: Callable[..., Any]  # (state, params, rng) -> (Proposal, state)
    tell: Callable[..., Any]  # (state, params, Generation) -> state
    init: Callable[[], Any]  # the empty State
    params: Callable[[RunSettings, RolloutFn], Any]  # this run's Params
    # (pop_size, evaluations used, budget, variant) -> the sizes ``ask`` gives a generation after the
    # first: what ``aiea study estimate`` prices (tests/evolution/test_plan.py holds it to real runs)
    plan: Callable[[int, int, int, str], GenerationPlan]
    audit_scores: str | None  # what its candidates are ranked by (INHERITANCE | FOREST | GP | another
    #                           model's name) and the audit measures; None: no model, nothing to audit
    variants: tuple[str, ...]  # RunConfig.variant values it has, the default first
    summary: str  # one line for help texts and the dashboard
    colour: str  # "#rrggbb": its line in the dashboard's charts (GET /api/algorithms) and the report's figures
    # an audited generation's other scores of the same candidates, (state, params, candidates,
    # generation) -> candidates (the AIEA family: the RFEA forest's and both Eq. 7 readings); None: none
    audit_extras: Callable[[History, Any, tuple[Candidate, ...], int], tuple[Candidate, ...]] | None = None

    @property
    def uses_surrogate(self) -> bool:
        """Ranks candidates with a model, so audits (every candidate also trained) measure something."""
        return self.audit_scores is not None

    @property
    def scored_by_inheritance(self) -> bool:
        """Its model is action inheritance (open-loop replays, error estimates: the AIEA family)."""
        return self.audit_scores == INHERITANCE


def _aiea(**switches) -> Callable[[RunSettings, RolloutFn], aiea.Params]:
    def params(config: RunSettings, rollout: RolloutFn) -> aiea.Params:
        return aiea.Params(config.task, config.pop_size, config.budget(), config.seed, rollout, config.variant,
                           error_reading=getattr(config, "error_reading", "column"), **switches)
    return params


def _ga(use_crossover: bool) -> Callable[[RunSettings, RolloutFn], ga.Params]:
    return lambda config, rollout: ga.Params(config.pop_size, config.budget(), use_crossover)


def _aiea_entry(name: str, label: str, summary: str, colour: str, **switches) -> Algorithm:
    return Algorithm(name, label, aiea.ask, aiea.tell, aiea.State, _aiea(**switches), aiea.plan, INHERITANCE,
                     PAPER_CODE, summary, colour, audit_extras=aiea.audit_extras)


def _ga_entry(name: str, label: str, summary: str, colour: str, use_crossover: bool) -> Algorithm:
    return Algorithm(name, label, ga.ask, ga.tell, ga.State, _ga(use_crossover), ga.plan, None, PAPER_CODE, summary,
                     colour)


ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    _aiea_entry("aiea", "AIEA", "action-inheritance surrogate with error estimation (the paper's)", "#2563eb"),
    _aiea_entry("aiea-noe", "AIEA-noE", "AIEA without error estimation (the Fig. 5-6 ablation)", "#7c3aed",
                with_error=False),
    _aiea_entry("aieac", "AIEAC", "AIEA whose O1 children come from crossover", "#0891b2", use_crossover=True),
    _ga_entry("ga", "GA", "EvoGym's genetic algorithm (mutation)", "#dc2626", use_crossover=False),
    _ga_entry("gac", "GAC", "EvoGym's GA with uniform crossover", "#ea580c", use_crossover=True),
    Algorithm("bo", "BO", bo.ask, bo.tell, bo.State,
              lambda config, rollout: bo.Params(config.pop_size, config.budget(), config.variant), bo.plan, GP,
              bo.POOLS, "Bayesian optimisation, a Hamming-kernel GP with batch Thompson sampling", "#16a34a"),
    Algorithm("rfea", "RFEA", rfea.ask, rfea.tell, rfea.State,
              lambda config, rollout: rfea.Params(config.pop_size, config.budget()), rfea.plan, FOREST, PAPER_CODE,
              "GA whose children are picked by a random forest", "#a16207"),
)}


def register(algorithm: Algorithm) -> Algorithm:
    """Add an algorithm to the table (after the built-in ones): the config, CLI, REST, dashboard,
    estimate and report take it from there. Refuses a name already taken or not lower case, and
    a colour that is not ``#rrggbb``."""
    if algorithm.name in ALGORITHMS:
        raise ValueError(f"algorithm {algorithm.name!r} is already registered")
    if not algorithm.name or algorithm.name != algorithm.name.lower() or "--" in algorithm.name:
        raise ValueError(f"algorithm name {algorithm.name!r}: lower case, no '--' (run ids are built from it)")
    if not (len(algorithm.colour) == 7 and algorithm.colour[0] == "#"
            and all(c in "0123456789abcdefABCDEF" for c in algorithm.colour[1:])):
        raise ValueError(f"algorithm {algorithm.name!r}: colour {algorithm.colour!r} is not #rrggbb")
    if not algorithm.variants:
        raise ValueError(f"algorithm {algorithm.name!r} needs at least one variant (its default)")
    ALGORITHMS[algorithm.name] = algorithm
    return algorithm


def unregister(name: str) -> Algorithm:
    """Take a registered algorithm out again (a test's toy, or a plug-in unloaded)."""
    return ALGORITHMS.pop(name)


def names(flag: str | None = None) -> tuple[str, ...]:
    """The algorithm names, all of them or those whose boolean attribute ``flag`` is true."""
    return tuple(a.name for a in ALGORITHMS.values() if flag is None or getattr(a, flag))


def variants() -> tuple[str, ...]:
    """Every RunConfig.variant value, in first-seen order (paper, code, mutants, then a registered one's)."""
    return tuple(dict.fromkeys(v for a in ALGORITHMS.values() for v in a.variants))


def get(name: str) -> Algorithm:
    """The entry of ``name``; a ValueError naming the known ones otherwise (a config error, not a crash)."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"unknown algorithm {name!r}; one of {' | '.join(ALGORITHMS)}") from None


def check_variant(algorithm: str, variant: str) -> None:
    """Refuse a variant the algorithm does not have (e.g. ``mutants`` for AIEA) before anything runs."""
    known = get(algorithm).variants
    if variant not in known:
        raise ValueError(f"algorithm {algorithm!r} has no variant {variant!r} (it has {' | '.join(known)})")


def _known_name(name: str) -> str:
    get(name)
    return name


def _known_variant(variant: str) -> str:
    if variant not in variants():
        raise ValueError(f"unknown variant {variant!r}; one of {' | '.join(variants())}")
    return variant


# Field types for a pydantic model (RunConfig, StudySpec): checked against the table when a value
# is validated, not when the model class is made, and the JSON schema (OpenAPI) lists the names
# as an enum when the schema is generated.
AlgorithmName = Annotated[str, AfterValidator(_known_name),
                          Field(json_schema_extra=lambda schema: schema.update(enum=list(names())))]
VariantName = Annotated[str, AfterValidator(_known_variant),
                        Field(json_schema_extra=lambda schema: schema.update(enum=list(variants())))]
