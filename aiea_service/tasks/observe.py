"""Observation components (evogym-spec.md §8.5), batched and in simulator units.

Each component maps the post-step snapshot to columns of the observation. ``rel_pos`` has
2N columns for a robot of N points (all x offsets first, then all y offsets, in point order).
"""

from __future__ import annotations

import numpy as np

FIXED_WIDTH = {
    "vel_com": 2,  # robot centre-of-mass velocity
    "package_rel_com": 2,  # package com minus robot com
    "package_vel": 2,  # package com velocity
}
COMPONENTS = tuple(FIXED_WIDTH) + ("rel_pos",)


def component_width(name: str, n_robot_points: int) -> int:
    if name == "rel_pos":
        return 2 * n_robot_points
    if name not in FIXED_WIDTH:
        raise KeyError(f"unknown observation component {name!r}")
    return FIXED_WIDTH[name]


def build_index(components: tuple[str, ...], n_points: np.ndarray, n_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Gather map from the wide feature matrix (rel_pos padded to n_max) to each instance's obs.

    Returns (index (B, D_max), dims (B,)); padded entries point at column 0 and are masked.
    """
    dims = np.array([sum(component_width(c, int(n)) for c in components) for n in n_points])
    index = np.zeros((len(n_points), int(dims.max())), dtype=np.int64)
    for b, n in enumerate(n_points):
        cols, wide = [], 0
        for c in components:
            if c == "rel_pos":
                cols += list(range(wide, wide + n)) + list(range(wide + n_max, wide + n_max + n))
                wide += 2 * n_max
            else:
                cols += list(range(wide, wide + FIXED_WIDTH[c]))
                wide += FIXED_WIDTH[c]
        index[b, : len(cols)] = cols
    return index, dims


def wide_features(components: tuple[str, ...], pos: np.ndarray, vel: np.ndarray, masks: dict[str, np.ndarray],
                  n_max: int) -> np.ndarray:
    """(B, wide) features; robot points are the first points of every instance."""
    robot = masks["robot"]
    cnt = np.maximum(robot.sum(axis=1), 1)[:, None]
    com = (pos * robot[..., None]).sum(axis=1) / cnt
    parts = []
    for c in components:
        if c == "vel_com":
            parts.append((vel * robot[..., None]).sum(axis=1) / cnt)
        elif c == "rel_pos":
            rel = pos[:, :n_max, :] - com[:, None, :]
            parts.append(rel[:, :, 0])
            parts.append(rel[:, :, 1])
        elif c == "package_rel_com":
            m = masks["package"]
            pc = (pos * m[..., None]).sum(axis=1) / np.maximum(m.sum(axis=1), 1)[:, None]
            parts.append(pc - com)
        elif c == "package_vel":
            m = masks["package"]
            parts.append((vel * m[..., None]).sum(axis=1) / np.maximum(m.sum(axis=1), 1)[:, None])
        else:
            raise KeyError(f"unknown observation component {c!r}")
    return np.concatenate(parts, axis=1)
