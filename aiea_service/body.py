"""The body vocabulary: voxel codes, the action range, parsing and validity, EvoGym's random body.

Pure numpy (safe to import before Taichi); every layer that handles a body — the simulator,
the tasks, the search, the archive, the API — reads it through this module, so a body is
parsed and checked one way everywhere.

Codes follow EvoGym (docs/evogym-physics.md §1): row 0 of a body is its top row, flattened
indices are row-major, and actuator order is the row-major order of codes 3 and 4.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

EMPTY, RIGID, SOFT, H_ACT, V_ACT, FIXED = 0, 1, 2, 3, 4, 5
ACTUATORS = (H_ACT, V_ACT)
BODY_CODES = (EMPTY, RIGID, SOFT, H_ACT, V_ACT)  # FIXED is terrain only, never part of a body
NAMES = {EMPTY: "empty", RIGID: "rigid", SOFT: "soft", H_ACT: "h_act", V_ACT: "v_act", FIXED: "fixed"}

#: A voxel's edge in simulator units (EvoGym's ObjectCreator places corner c of a body at X*0.1 + c*0.1);
#: the tasks' thresholds and sight lines are multiples of it (docs/evogym-physics.md §1).
VOXEL_SIZE = 0.1

#: The range of an actuator's action (target length ratio), EvoGym's clip.
ACTION_LOW, ACTION_HIGH = 0.6, 1.6

#: EvoGym's voxel distribution: weights [0.6, 0.2, 0.2, 0.2, 0.2] normalised, i.e. empty 3/7 and
#: each material 1/7 (evogym ``sample_robot`` and ``mutate``).
VOXEL_PROBS = np.array([0.6, 0.2, 0.2, 0.2, 0.2]) / 1.4
DEFAULT_SHAPE = (5, 5)  # the paper's design space
MAX_SIDE = 16  # the largest body side the service accepts from users
SAMPLE_DRAWS = 10_000  # a valid 5x5 sample takes ~3 draws on average; this bound is never hit in practice

_ALLOWED = "(allowed: 0 empty, 1 rigid, 2 soft, 3 horizontal actuator, 4 vertical actuator)"


class BodyError(ValueError):
    """A body that EvoGym would refuse (shape, codes, connectivity, actuators)."""


class SearchExhaustedError(RuntimeError):
    """A search for a new body gave up after its bounded number of draws (instead of looping forever).

    Attributes say why every draw was refused, so a caller can tell an exhausted neighbourhood
    (all duplicates) from an operator that keeps producing invalid bodies.
    """

    def __init__(self, what: str, draws: int, invalid: int, evaluated: int, generated: int):
        self.what, self.draws = what, draws
        self.invalid, self.evaluated, self.generated = invalid, evaluated, generated
        super().__init__(
            f"no new body found for {what} in {draws} draws: {invalid} proposals invalid (operator gave up), "
            f"{evaluated} already really evaluated in this run, {generated} already generated in this generation"
        )


def as_grid(data: Any, name: str = "body", max_side: int | None = None) -> np.ndarray:
    """A well-formed voxel grid (rectangular, 2-D, codes 0-4) as a fresh int8 array.

    Validity (connected, an actuator) is not required: the search's operators make and check
    invalid grids on purpose. Raises BodyError with a one-line reason naming ``name``.
    """
    try:
        arr = np.asarray(data)
    except (ValueError, TypeError):  # ragged lists etc.
        raise BodyError(f"{name} is not a rectangular 2-D array (rows of different lengths?)") from None
    if arr.dtype == object or arr.ndim != 2:
        raise BodyError(f"{name} must be a rectangular 2-D array of voxel codes, got shape {arr.shape}")
    if arr.size == 0:
        raise BodyError(f"{name} is empty (shape has a zero side)")
    if max_side is not None and max(arr.shape) > max_side:
        raise BodyError(f"{name} shape {arr.shape} exceeds the maximum side {max_side}")
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise BodyError(f"{name} entries must be integers 0-4")
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise BodyError(f"{name} entries must be integers 0-4")
    bad = ~np.isin(arr, BODY_CODES)
    if bad.any():
        r, c = map(int, np.argwhere(bad)[0])
        raise BodyError(f"{name} has invalid voxel code {arr[r, c].item()!r} at row {r}, column {c} {_ALLOWED}")
    return arr.astype(np.int8)


def as_body(data: Any, max_side: int = MAX_SIDE) -> np.ndarray:
    """Parse and validate a body (``as_grid`` plus EvoGym's validity); return it as 2-D int8.

    Raises BodyError with a one-line reason for every way a body can be invalid.
    """
    body = as_grid(data, max_side=max_side)
    problem = _validity_problem(body)
    if problem:
        raise BodyError(problem)
    return body


def _validity_problem(grid: np.ndarray) -> str | None:
    if not (grid != EMPTY).any():
        return "body has no voxels"
    if not np.isin(grid, ACTUATORS).any():
        return "body has no actuator (needs at least one voxel of code 3 or 4)"
    n_comp = count_components(grid)
    if n_comp != 1:
        return f"body is not 4-connected: its voxels form {n_comp} separate pieces"
    return None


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


def is_valid(data: Any) -> bool:
    """EvoGym's constraint: voxel codes 0-4, 4-connected, at least one actuator."""
    try:
        as_body(data)
    except BodyError:
        return False
    return True


def actuator_count(body: Any) -> int:
    return int(np.isin(np.asarray(body), ACTUATORS).sum())


def _check_shape(shape: tuple[int, int]) -> tuple[int, int]:
    if len(shape) != 2 or min(shape) < 1:
        raise ValueError(f"shape must be two positive sides, got {shape!r}")
    return int(shape[0]), int(shape[1])


def sample_voxels(rng: np.random.Generator, shape: tuple[int, int] = DEFAULT_SHAPE) -> np.ndarray:
    """One i.i.d. draw of every cell from EvoGym's voxel distribution (validity not checked)."""
    return rng.choice(len(VOXEL_PROBS), size=_check_shape(shape), p=VOXEL_PROBS).astype(np.int8)


def random_body(rng: np.random.Generator, shape: tuple[int, int] = DEFAULT_SHAPE,
                max_draws: int = SAMPLE_DRAWS) -> np.ndarray:
    """EvoGym's ``sample_robot``: redraw the whole grid until it is connected and has an actuator.

    Bounded: SearchExhaustedError after ``max_draws`` grids (EvoGym loops for ever).
    """
    if int(max_draws) != max_draws or max_draws < 1:
        raise ValueError(f"max_draws must be a positive integer, got {max_draws!r}")
    for _ in range(int(max_draws)):
        body = sample_voxels(rng, shape)
        if is_valid(body):
            return body
    raise SearchExhaustedError(f"a random {shape[0]}x{shape[1]} body", int(max_draws), int(max_draws), 0, 0)
