"""Random actions for filling columns (Alg. 2) and perturbing them (Eq. 7), per variant.

``paper``: i.i.d. U(0.6, 1.6), the env's valid action range (the paper says only "random actions";
the issue fixes U(0.6, 1.6)). ``code``: the authors' i.i.d. U(-1.6, 1.6), which the env clips to
[0.6, 1.6], so about 68.75 % of the draws act as 0.6 (full contraction) (docs/authors-code.md §3, §4).
The code variant's draws are returned already clipped: the env would clip them identically, and the
stored matrices then stay in env space.
"""

from __future__ import annotations

import numpy as np

from ..body import ACTION_HIGH, ACTION_LOW

PAPER, CODE = "paper", "code"
VARIANTS = (PAPER, CODE)
CODE_RAW_LOW = -1.6


def check_variant(variant: str) -> str:
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    return variant


def random_actions(rng: np.random.Generator, shape: tuple[int, ...], variant: str = PAPER) -> np.ndarray:
    """Random actions of the given shape in env space (see the module docstring for the variants)."""
    check_variant(variant)
    if variant == PAPER:
        return rng.uniform(ACTION_LOW, ACTION_HIGH, size=shape)
    return np.clip(rng.uniform(CODE_RAW_LOW, ACTION_HIGH, size=shape), ACTION_LOW, ACTION_HIGH)
