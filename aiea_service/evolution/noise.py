"""Random actions for filling columns (Alg. 2) and perturbing them (Eq. 7), per variant.

The paper names no distribution: its fill uses "random actions" (Sec. III-C) and its perturbation
r_j "random numbers" (Sec. III-D). ``paper``: i.i.d. U(0.6, 1.6), the env's valid action range
(docs/evogym-physics.md §8.1), this project's reading of those words. ``code``: what the authors'
released code draws, i.i.d. U(-1.6, 1.6), which the env clips to [0.6, 1.6], so 2.2 / 3.2 = 68.75 %
of the draws act as 0.6 (full contraction) (docs/authors-code.md §3 for the fill, §4 for the
perturbation). The code variant's draws are returned already clipped: the env would clip them
identically, and the stored matrices then stay in env space.

Eq. 7's two readings of a*_m + r_j (``RunConfig.error_reading``): ``column`` (default, the authors'
code) replaces column j with ``random_actions``; ``additive`` (the paper's formula, r_j zero but in
column j) adds ``additive_noise`` to column j and clips to the env's range. The additive noise is
the same draw centred on zero (the variant's range less its midpoint: U(-0.5, 0.5) for ``paper``,
the authors' U(-1.6, 1.6) for ``code``), so both readings consume a stream identically.
"""

from __future__ import annotations

import numpy as np

from ..body import ACTION_HIGH, ACTION_LOW

PAPER, CODE = "paper", "code"
VARIANTS = (PAPER, CODE)
COLUMN, ADDITIVE = "column", "additive"
READINGS = (COLUMN, ADDITIVE)
CODE_RAW_LOW = -1.6


def check_noise_variant(variant: str) -> str:
    """Refuse a noise variant these functions do not draw (a run's variant is checked once, for its
    algorithm, by ``registry.check_variant``; this guards direct callers)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    return variant


def random_actions(rng: np.random.Generator, shape: tuple[int, ...], variant: str = PAPER) -> np.ndarray:
    """Random actions of the given shape in env space (see the module docstring for the variants)."""
    check_noise_variant(variant)
    if variant == PAPER:
        return rng.uniform(ACTION_LOW, ACTION_HIGH, size=shape)
    return np.clip(rng.uniform(CODE_RAW_LOW, ACTION_HIGH, size=shape), ACTION_LOW, ACTION_HIGH)


def check_reading(reading: str) -> str:
    if reading not in READINGS:
        raise ValueError(f"error reading must be one of {READINGS}, got {reading!r}")
    return reading


def additive_noise(rng: np.random.Generator, shape: tuple[int, ...], variant: str = PAPER) -> np.ndarray:
    """Zero-centred random numbers for the additive reading: one uniform draw per element, as
    ``random_actions`` makes, less the midpoint of its range (unclipped)."""
    check_noise_variant(variant)
    if variant == PAPER:
        return rng.uniform(ACTION_LOW, ACTION_HIGH, size=shape) - (ACTION_LOW + ACTION_HIGH) / 2
    return rng.uniform(CODE_RAW_LOW, ACTION_HIGH, size=shape) - (CODE_RAW_LOW + ACTION_HIGH) / 2
