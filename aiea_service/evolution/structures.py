"""Body operators of the evolutionary search: mutation, crossover, hashing, dedupe.

Everything follows EvoGym's GA (which AIEA reuses, docs/authors-code.md §1) unless marked otherwise,
and every random draw comes from the numpy ``Generator`` passed in (never a global RNG), so a
run is reproducible from its seed and resumable from its archive.

Bodies, their voxel distribution, validity and EvoGym's random body are the body vocabulary's
(``aiea_service.body``); 5x5 in the paper.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from ..body import DEFAULT_SHAPE, VOXEL_PROBS, SearchExhaustedError, as_grid, is_valid, random_body

MUTATION_RATE = 0.1
MUTATION_ATTEMPTS = 50
CROSSOVER_PROB = 0.9
CROSSOVER_SWAP_PROB = 0.3
CROSSOVER_ATTEMPTS = 20
SEARCH_DRAWS = 1_000

Validator = Callable[[np.ndarray], bool]


# ---------------------------------------------------------------------------------------------
# validation helpers
def _check_prob(value: float, name: str) -> None:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")


def _check_count(value: int, name: str) -> None:
    if int(value) != value or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


# ---------------------------------------------------------------------------------------------
def perturb_voxels(body: object, rng: np.random.Generator, rate: float = MUTATION_RATE) -> np.ndarray:
    """One mutation pass: each cell, with probability ``rate``, is redrawn from EvoGym's voxel
    distribution (which may give the same code again). Returns a new array; validity not checked."""
    _check_prob(rate, "rate")
    grid = as_grid(body)
    redraw = rng.random(grid.shape) < rate
    fresh = rng.choice(len(VOXEL_PROBS), size=grid.shape, p=VOXEL_PROBS).astype(np.int8)
    grid[redraw] = fresh[redraw]
    return grid


def mutate(parent: object, rng: np.random.Generator, rate: float = MUTATION_RATE,
           max_attempts: int = MUTATION_ATTEMPTS, validator: Validator = is_valid) -> np.ndarray | None:
    """EvoGym's ``mutate``: up to ``max_attempts`` passes of ``perturb_voxels``; return the first valid
    result, or None.

    As in EvoGym, a failed attempt is not undone: the next pass mutates the already mutated grid, so
    changes accumulate across attempts. ``validator`` lets a caller add constraints (default: EvoGym's).
    The parent is never modified. A child equal to its parent is possible (dedupe rejects it later).
    """
    _check_count(max_attempts, "max_attempts")
    child = as_grid(parent, "parent")
    for _ in range(int(max_attempts)):
        child = perturb_voxels(child, rng, rate)
        if validator(child):
            return child
    return None


@dataclass(frozen=True)
class CrossoverResult:
    """Two children of a uniform crossover and how they came about.

    ``applied`` is False when the crossover draw (probability ``1 - p_crossover``) skipped it: the
    children are then copies of the parents. ``fell_back[i]`` is True when child i got no valid
    crossed version within the attempts and is a copy of its own parent (child 0 of parent a).
    """

    children: tuple[np.ndarray, np.ndarray]
    applied: bool
    attempts: int
    fell_back: tuple[bool, bool]


def crossover(parent_a: object, parent_b: object, rng: np.random.Generator, p_crossover: float = CROSSOVER_PROB,
              p_swap: float = CROSSOVER_SWAP_PROB, max_attempts: int = CROSSOVER_ATTEMPTS,
              validator: Validator = is_valid) -> CrossoverResult:
    """Uniform crossover as in the paper's GAC/AIEAC study (§IV-D2): with probability ``p_crossover``
    the parents exchange each voxel independently with probability ``p_swap``.

    One swap mask makes two complementary children. An invalid child is retried with a fresh mask,
    at most ``max_attempts`` masks in all; each child slot keeps its first valid version (so the two
    children may come from different masks), and a slot with none falls back to a copy of its own
    parent. Callers mutate the children afterwards, as GAC does. (The authors' code has a
    contiguous 5-gene swap instead, docs/authors-code.md §6; not offered.)
    """
    _check_prob(p_crossover, "p_crossover")
    _check_prob(p_swap, "p_swap")
    _check_count(max_attempts, "max_attempts")
    a, b = as_grid(parent_a, "parent_a"), as_grid(parent_b, "parent_b")
    if a.shape != b.shape:
        raise ValueError(f"parents must have the same shape, got {a.shape} and {b.shape}")
    if not rng.random() < p_crossover:
        return CrossoverResult((a, b), applied=False, attempts=0, fell_back=(False, False))
    found: list[np.ndarray | None] = [None, None]
    attempts = 0
    while attempts < max_attempts and (found[0] is None or found[1] is None):
        attempts += 1
        swap = rng.random(a.shape) < p_swap
        for i, child in enumerate((np.where(swap, b, a), np.where(swap, a, b))):
            if found[i] is None and validator(child):
                found[i] = child.astype(np.int8)
    children = (found[0] if found[0] is not None else a, found[1] if found[1] is not None else b)
    return CrossoverResult(children, applied=True, attempts=attempts, fell_back=(found[0] is None, found[1] is None))


@dataclass(frozen=True)
class Offspring:
    """Children of one pair of parents by the paper's GAC/AIEAC operator: uniform crossover
    (``crossover``, which may be skipped), then EvoGym's mutation of each child."""

    children: tuple[np.ndarray, ...]  # after mutation: new, valid bodies
    crossover: CrossoverResult  # the crossover step (its children are the ones before mutation)


# ---------------------------------------------------------------------------------------------
def body_hash(body: object) -> str:
    """Canonical id of a body: sha1 (hex) of its shape and its int8 cells in row-major order.

    Independent of the input's dtype, memory layout, process and numpy version (int8 bytes have
    no byte order), so it can key an archive and a resumed run.
    """
    grid = np.ascontiguousarray(as_grid(body))
    h, w = grid.shape
    return hashlib.sha1(f"aiea-body-v1:{h}x{w}:".encode() + grid.tobytes(order="C")).hexdigest()


class DesignIndex:
    """Which bodies a run may still propose.

    A candidate is refused when its body was already really evaluated in the run, or was already
    generated in the current generation (across all of that generation's operators). Bodies only
    generated (scored by the surrogate, not selected) may be generated again in a later generation.
    """

    def __init__(self, evaluated: Iterable[object] = ()):
        self._evaluated: set[str] = set()
        self._generation: set[str] = set()
        for item in evaluated:
            self.add_evaluated(item)

    @staticmethod
    def _key(item: object) -> str:
        if isinstance(item, str):
            if len(item) != 40 or any(c not in "0123456789abcdef" for c in item):
                raise ValueError(f"expected a body or a 40-character body_hash, got the string {item!r}")
            return item
        return body_hash(item)

    def add_evaluated(self, item: object) -> None:
        """Record a really evaluated body (or its hash); it can never be proposed again in this run."""
        self._evaluated.add(self._key(item))

    def start_generation(self) -> None:
        """Forget the bodies generated so far (a new generation may regenerate them)."""
        self._generation.clear()

    def search(self, propose: Callable[[], np.ndarray | None], what: str = "a new body",
               max_draws: int = SEARCH_DRAWS) -> np.ndarray:
        """Call ``propose`` until it returns a new body, claim it and return it.

        A proposal of None (e.g. a mutation that gave up) counts as a draw. After ``max_draws``
        refused draws raise SearchExhaustedError, so an exhausted neighbourhood stops the run with a
        reason instead of hanging it (the authors' local search can loop forever).
        """
        _check_count(max_draws, "max_draws")
        invalid = evaluated = generated = 0
        for _ in range(int(max_draws)):
            body = propose()
            if body is None:
                invalid += 1
                continue
            key = self._key(body)
            if key in self._evaluated:
                evaluated += 1
            elif key in self._generation:
                generated += 1
            else:
                self._generation.add(key)
                return np.asarray(body, dtype=np.int8)
        raise SearchExhaustedError(what, int(max_draws), invalid, evaluated, generated)

    def new_random(self, rng: np.random.Generator, shape: tuple[int, int] = DEFAULT_SHAPE,
                   max_draws: int = SEARCH_DRAWS) -> np.ndarray:
        """A new random valid body (initial population, BO pools)."""
        return self.search(lambda: random_body(rng, shape), what=f"a random {shape[0]}x{shape[1]} body",
                           max_draws=max_draws)

    def new_offspring(self, parent_a: object, parent_b: object, rng: np.random.Generator,
                      n_children: int = 2, p_crossover: float = CROSSOVER_PROB,
                      p_swap: float = CROSSOVER_SWAP_PROB, rate: float = MUTATION_RATE) -> Offspring:
        """The paper's crossover variants (§IV-D2): crossover with probability ``p_crossover``
        (each voxel swapped with probability ``p_swap``), then EvoGym's mutation (``rate``) of
        each child; the first ``n_children`` (1 or 2) children are returned. A mutation that
        gives an invalid or already known body is redrawn from the same crossed child."""
        if n_children not in (1, 2):
            raise ValueError(f"n_children must be 1 or 2, got {n_children!r}")
        crossed = crossover(parent_a, parent_b, rng, p_crossover, p_swap)
        children = tuple(self.new_mutant(child, rng, rate) for child in crossed.children[:n_children])
        return Offspring(children, crossed)

    def new_mutant(self, parent: object, rng: np.random.Generator, rate: float = MUTATION_RATE,
                   max_attempts: int = MUTATION_ATTEMPTS, max_draws: int = SEARCH_DRAWS) -> np.ndarray:
        """A new valid mutant of ``parent`` (each draw is one full ``mutate`` of the parent)."""
        grid = as_grid(parent, "parent")
        return self.search(lambda: mutate(grid, rng, rate, max_attempts),
                           what=f"a mutant of body {body_hash(grid)[:12]}", max_draws=max_draws)
