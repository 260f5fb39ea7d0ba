"""Voxel codes and body validation (pure numpy: safe to import before Taichi).

Codes follow EvoGym (docs/evogym-physics.md §1): row 0 of a body is its top row, flattened
indices are row-major, and actuator order is the row-major order of codes 3 and 4.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

EMPTY, RIGID, SOFT, H_ACT, V_ACT, FIXED = 0, 1, 2, 3, 4, 5
ACTUATORS = (H_ACT, V_ACT)
BODY_CODES = (EMPTY, RIGID, SOFT, H_ACT, V_ACT)
NAMES = {EMPTY: "empty", RIGID: "rigid", SOFT: "soft", H_ACT: "h_act", V_ACT: "v_act", FIXED: "fixed"}

ACTION_LOW, ACTION_HIGH = 0.6, 1.6


class BodyError(ValueError):
    """A body that EvoGym would refuse (shape, codes, connectivity, actuators)."""


def as_body(data: Any, max_side: int = 16) -> np.ndarray:
    """Parse and validate a body; return it as a 2-D int8 array.

    Raises BodyError with a one-line reason for every way a body can be invalid.
    """
    try:
        arr = np.asarray(data)
    except (ValueError, TypeError):  # ragged lists etc.
        raise BodyError("body is not a rectangular 2-D array (rows of different lengths?)") from None
    if arr.dtype == object or arr.ndim != 2:
        raise BodyError(f"body must be a rectangular 2-D array of voxel codes, got shape {arr.shape}")
    if arr.size == 0:
        raise BodyError("body is empty (shape has a zero side)")
    if max(arr.shape) > max_side:
        raise BodyError(f"body shape {arr.shape} exceeds the maximum side {max_side}")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise BodyError("body entries must be integers 0-4")
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise BodyError("body entries must be integers 0-4")
    bad = ~np.isin(arr, BODY_CODES)
    if bad.any():
        r, c = map(int, np.argwhere(bad)[0])
        raise BodyError(
            f"body has invalid voxel code {arr[r, c].item()!r} at row {r}, column {c} "
            "(allowed: 0 empty, 1 rigid, 2 soft, 3 horizontal actuator, 4 vertical actuator)"
        )
    body = arr.astype(np.int8)
    if not (body != EMPTY).any():
        raise BodyError("body has no voxels")
    if not np.isin(body, ACTUATORS).any():
        raise BodyError("body has no actuator (needs at least one voxel of code 3 or 4)")
    n_comp = count_components(body)
    if n_comp != 1:
        raise BodyError(f"body is not 4-connected: its voxels form {n_comp} separate pieces")
    return body


def count_components(grid: np.ndarray) -> int:
    """Number of 4-connected components of non-empty cells."""
    filled = grid != EMPTY
    seen = np.zeros_like(filled)
    h, w = grid.shape
    count = 0
    for r0 in range(h):
        for c0 in range(w):
            if not filled[r0, c0] or seen[r0, c0]:
                continue
            count += 1
            queue = deque([(r0, c0)])
            seen[r0, c0] = True
            while queue:
                r, c = queue.popleft()
                for rr, cc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                    if 0 <= rr < h and 0 <= cc < w and filled[rr, cc] and not seen[rr, cc]:
                        seen[rr, cc] = True
                        queue.append((rr, cc))
    return count


def is_valid_body(data: Any) -> bool:
    try:
        as_body(data)
    except BodyError:
        return False
    return True


def actuator_count(body: np.ndarray) -> int:
    return int(np.isin(body, ACTUATORS).sum())


def random_body(rng: np.random.Generator, shape: tuple[int, int] = (5, 5)) -> np.ndarray:
    """EvoGym's default sampling distribution (empty 3/7, each material 1/7), resampled until valid."""
    probs = np.array([0.6, 0.2, 0.2, 0.2, 0.2])
    probs = probs / probs.sum()
    while True:
        body = rng.choice(5, size=shape, p=probs).astype(np.int8)
        if is_valid_body(body):
            return body
