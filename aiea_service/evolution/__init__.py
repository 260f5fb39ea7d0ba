"""The evolutionary search over bodies: structure operators and the action-inheritance surrogate.

- ``structures``: EvoGym's mutation, uniform crossover, body hash, ``DesignIndex`` (the bodies a run may
  still propose; sampling and validity: ``aiea_service.body``)
- ``designs``: a really evaluated design (body, a*, fitness) as the surrogate sees it
- ``matching``: nearest evaluated design by Hamming distance (Eq. 4)
- ``noise``: random fill / perturbation actions per variant (paper, code)
- ``inheritance``: extract and fill (Alg. 2)
- ``error_estimation``: e_m (Eq. 7), per variant
- ``replay``: F(s, A) through an injectable batched rollout function
- ``surrogate``: a whole generation scored in batched rollout calls
- ``state``: the shared records (Candidate, RealDesign, Proposal, Generation, History, Proposer)
- ``aiea``, ``ga``, ``bo``, ``rfea``: the algorithms, each ``plan``/``ask``/``tell`` over its frozen State/Params
- ``registry``: the one table of algorithms (names, labels, colours, variants, the hooks) and ``register``
- ``run``: the one run loop (ask, write, train, tell; resume = tell folded over the stored generations)

Pure numpy: importing this package does not import Taichi.
"""

from .designs import EvaluatedDesign
from .error_estimation import ErrorEstimate, estimate_errors
from .inheritance import Inheritance, inherit_actions
from .matching import Match, hamming, match, match_all
from .noise import CODE, PAPER, VARIANTS
from .structures import (
    CrossoverResult,
    DesignIndex,
    SearchExhaustedError,
    body_hash,
    crossover,
    mutate,
)
from .surrogate import GenerationScores, SurrogateScore, score_generation

__all__ = [
    "CODE", "PAPER", "VARIANTS", "CrossoverResult", "DesignIndex", "ErrorEstimate", "EvaluatedDesign",
    "GenerationScores", "Inheritance", "Match", "SearchExhaustedError", "SurrogateScore", "body_hash", "crossover",
    "estimate_errors", "hamming", "inherit_actions", "match", "match_all", "mutate", "score_generation",
]
