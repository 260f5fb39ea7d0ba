"""Observation components (docs/evogym-physics.md §8.5), batched, in simulator units.

A task lists its components in order, e.g. ``("vel_com", "ort", "rel_pos", "floor:5")``.
``rel_pos`` has 2N columns for a robot of N points (all x offsets first, then all y, in
point order); ``obj_*`` refer to the task's tracked object (package or beam); ``floor:s`` /
``ceil:s`` are EvoGym's terrain sight lines over the task's terrain objects; ``goal`` is
BidirectionalWalker's (goal index, goal x, goal x - robot x).
"""

from __future__ import annotations

import numpy as np

from ..body import VOXEL_SIZE
from .geometry import orientation

FIXED_WIDTH = {"vel_com": 2, "ort": 1, "obj_rel_com": 2, "obj_vel": 2, "obj_ort": 1, "goal": 3}
SIGHT_RANGE = 5


def component_width(name: str, n_robot_points: int) -> int:
    if name == "rel_pos":
        return 2 * n_robot_points
    if name.startswith(("floor:", "ceil:")):
        return 2 * int(name.split(":")[1]) + 1
    if name not in FIXED_WIDTH:
        raise KeyError(f"unknown observation component {name!r}")
    return FIXED_WIDTH[name]


def _mean(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return (x * mask[..., None]).sum(axis=1) / np.maximum(mask.sum(axis=1), 1)[:, None]


def sight_lines(com: np.ndarray, pts: np.ndarray, valid: np.ndarray, s: int, below: bool) -> np.ndarray:
    """EvoGym's get_floor_obs / get_ceil_obs in voxel units, then x 0.1. (B, 2s+1)."""
    cx, cy = com[:, 0:1], com[:, 1:2]
    tx, ty = pts[..., 0], pts[..., 1]
    ok = valid & (tx > cx - (s + 0.5)) & (tx < cx + (s + 0.5)) & ((ty < cy) if below else (ty > cy))
    out = np.empty((len(com), 2 * s + 1))
    for k, i in enumerate(range(-s, s + 1)):
        win = ok & (tx > cx + (i - 0.5)) & (tx < cx + (i + 0.5))
        if below:
            best = np.where(win, ty, -np.inf).max(axis=1)
            elev = np.where(win.any(axis=1), best, cy[:, 0] - SIGHT_RANGE)
            out[:, k] = cy[:, 0] - elev
        else:
            best = np.where(win, ty, np.inf).min(axis=1)
            elev = np.where(win.any(axis=1), best, cy[:, 0] + SIGHT_RANGE)
            out[:, k] = elev - cy[:, 0]
    return np.clip(out, 0, SIGHT_RANGE) * VOXEL_SIZE


class Observer:
    """Builds the (B, D_max) observation of a batch from the simulator's snapshot."""

    def __init__(self, spec, sim):
        self.spec = spec
        self.components = spec.observation
        self.batch = sim.batch
        self.n_points = sim.n_robot_points
        self.n_max = int(self.n_points.max())
        self.masks = {"robot": sim.object_mask("robot")}
        for name in spec.objects:
            self.masks[name] = sim.object_mask(name)
        pos0 = np.zeros((sim.batch, sim.capacity["NP"], 2))
        for b, inst in enumerate(sim.instances):
            pos0[b, : len(inst.pos0)] = inst.pos0
        self.ref = pos0  # snapshot 0: the reference of the orientation estimate
        self._terrain(sim)
        self._build_index()

    def _terrain(self, sim) -> None:
        """Static terrain points (constant) and masks of moving terrain objects."""
        names = self.spec.terrain
        if not names or not any(c.startswith(("floor", "ceil")) for c in self.components):
            self.static_pts = np.zeros((self.batch, 0, 2))
            self.static_ok = np.zeros((self.batch, 0), dtype=bool)
            self.dyn_mask = np.zeros((self.batch, sim.capacity["NP"]), dtype=bool)
            return
        per = []
        dyn = np.zeros((self.batch, sim.capacity["NP"]), dtype=bool)
        for b, inst in enumerate(sim.instances):
            pts = [inst.static_pos[lo:hi] for n, (lo, hi) in inst.static_ranges.items() if n in names]
            per.append(np.concatenate(pts) if pts else np.zeros((0, 2)))
            for n in names:
                if n in inst.point_offset:
                    lo, hi = inst.object_range(n)
                    dyn[b, lo:hi] = True
        width = max([len(p) for p in per] + [0])
        self.static_pts = np.zeros((self.batch, width, 2))
        self.static_ok = np.zeros((self.batch, width), dtype=bool)
        for b, p in enumerate(per):
            self.static_pts[b, : len(p)] = p / VOXEL_SIZE
            self.static_ok[b, : len(p)] = True
        self.dyn_mask = dyn

    def _build_index(self) -> None:
        dims = np.array([sum(component_width(c, int(n)) for c in self.components) for n in self.n_points])
        index = np.zeros((self.batch, int(dims.max())), dtype=np.int64)
        for b, n in enumerate(self.n_points):
            cols, wide = [], 0
            for c in self.components:
                if c == "rel_pos":
                    cols += list(range(wide, wide + n)) + list(range(wide + self.n_max, wide + self.n_max + n))
                    wide += 2 * self.n_max
                else:
                    w = component_width(c, n)
                    cols += list(range(wide, wide + w))
                    wide += w
            index[b, : len(cols)] = cols
        self.index, self.dims = index, dims
        self.valid = np.arange(index.shape[1])[None, :] < dims[:, None]

    def robot_orientation(self, pos: np.ndarray) -> np.ndarray:
        return orientation(pos, self.ref, self.masks["robot"])

    def observe(self, pos: np.ndarray, vel: np.ndarray, state: dict) -> np.ndarray:
        robot = self.masks["robot"]
        com = _mean(pos, robot)
        obj = self.spec.objects[0] if self.spec.objects else None
        parts = []
        for c in self.components:
            if c == "vel_com":
                parts.append(_mean(vel, robot))
            elif c == "rel_pos":
                rel = pos[:, : self.n_max, :] - com[:, None, :]
                parts += [rel[:, :, 0], rel[:, :, 1]]
            elif c == "ort":
                parts.append(self.robot_orientation(pos)[:, None])
            elif c == "obj_rel_com":
                parts.append(_mean(pos, self.masks[obj]) - com)
            elif c == "obj_vel":
                parts.append(_mean(vel, self.masks[obj]))
            elif c == "obj_ort":
                parts.append(orientation(pos, self.ref, self.masks[obj])[:, None])
            elif c == "goal":
                parts.append(state["goal_obs"])
            elif c.startswith(("floor:", "ceil:")):
                s = int(c.split(":")[1])
                # EvoGym computes these in voxel units (positions / VOXEL_SIZE).
                pv = pos / VOXEL_SIZE
                rc = _mean(pv, robot)
                pts = np.concatenate([self.static_pts, pv], axis=1)
                ok = np.concatenate([self.static_ok, self.dyn_mask], axis=1)
                parts.append(sight_lines(rc, pts, ok, s, below=c.startswith("floor")))
            else:
                raise KeyError(f"unknown observation component {c!r}")
        wide = np.concatenate(parts, axis=1)
        return np.where(self.valid, np.take_along_axis(wide, self.index, axis=1), 0.0)
