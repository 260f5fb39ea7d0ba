"""EvoGym world files (JSON) and robot placement (docs/evogym-physics.md §7).

A world is a set of named objects on an integer grid (y = 0 is the bottom row). The product
ships its own copies of EvoGym's world files in ``aiea_service/sim/worlds`` (MIT licence
beside them).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..body import ACTUATORS, EMPTY

WORLDS_DIR = Path(__file__).parent / "worlds"


class WorldError(ValueError):
    """A world that cannot be built (unknown file, overlap, bad object)."""


@dataclass(frozen=True)
class WorldObject:
    """One object: its structure (row 0 = top), its bottom-left grid cell, and connections.

    ``links`` holds unordered pairs of flattened structure indices that are joined
    (EvoGym's connection list); the default is full 4-connectivity.
    """

    name: str
    structure: np.ndarray
    x: int
    y: int
    links: frozenset[tuple[int, int]] = field(default_factory=frozenset)

    @property
    def is_robot(self) -> bool:
        return bool(np.isin(self.structure, ACTUATORS).any())

    def cells(self) -> set[tuple[int, int]]:
        """World grid cells (x, y) covered by non-empty voxels."""
        h = self.structure.shape[0]
        rows, cols = np.nonzero(self.structure != EMPTY)
        return {(self.x + int(c), self.y + h - 1 - int(r)) for r, c in zip(rows, cols)}


def full_links(structure: np.ndarray) -> frozenset[tuple[int, int]]:
    """Every pair of 4-adjacent non-empty voxels (EvoGym's get_full_connectivity)."""
    h, w = structure.shape
    out = set()
    for r in range(h):
        for c in range(w):
            if structure[r, c] == EMPTY:
                continue
            if c + 1 < w and structure[r, c + 1] != EMPTY:
                out.add((r * w + c, r * w + c + 1))
            if r + 1 < h and structure[r + 1, c] != EMPTY:
                out.add((r * w + c, (r + 1) * w + c))
    return frozenset(out)


def make_object(name: str, structure: np.ndarray, x: int, y: int) -> WorldObject:
    structure = np.asarray(structure, dtype=np.int8)
    return WorldObject(name, structure, int(x), int(y), full_links(structure))


@dataclass(frozen=True)
class World:
    width: int
    height: int
    objects: tuple[WorldObject, ...]

    def object(self, name: str) -> WorldObject:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(name)

    def with_object(self, obj: WorldObject) -> World:
        """Add an object; its bounding rectangle must be free (EvoGym's add_from_array rule)."""
        if any(o.name == obj.name for o in self.objects):
            raise WorldError(f"world already has an object named {obj.name!r}")
        h, w = obj.structure.shape
        rect = {(obj.x + c, obj.y + r) for r in range(h) for c in range(w)}
        for other in self.objects:
            clash = rect & other.cells()
            if clash:
                cx, cy = sorted(clash)[0]
                raise WorldError(
                    f"{obj.name} at ({obj.x}, {obj.y}) overlaps {other.name} at grid cell ({cx}, {cy})"
                )
        if obj.x < 0 or obj.y < 0:
            raise WorldError(f"{obj.name} placed outside the world at ({obj.x}, {obj.y})")
        return World(max(self.width, obj.x + w), max(self.height, obj.y + h), self.objects + (obj,))

    def load_order(self) -> tuple[WorldObject, ...]:
        """Robots first, then the rest, each group sorted by name (EvoSim's order, §7.3)."""
        return tuple(sorted(self.objects, key=lambda o: (0 if o.is_robot else 1, o.name)))


def _object_from_json(name: str, data: dict, grid_width: int) -> WorldObject:
    indices = [int(i) for i in data["indices"]]
    types = [int(t) for t in data["types"]]
    if not indices:
        raise WorldError(f"object {name} has no voxels")
    xs = [i % grid_width for i in indices]
    ys = [i // grid_width for i in indices]
    x0, y0 = min(xs), min(ys)
    w, h = max(xs) - x0 + 1, max(ys) - y0 + 1
    structure = np.zeros((h, w), dtype=np.int8)
    local = {}
    for idx, x, y, t in zip(indices, xs, ys, types):
        r, c = (h - 1) - (y - y0), x - x0  # row 0 = top
        structure[r, c] = t
        local[idx] = r * w + c
    links = set()
    for key, neighbours in data.get("neighbors", {}).items():
        a = local.get(int(key))
        for nb in neighbours:
            b = local.get(int(nb))
            if a is None or b is None:
                raise WorldError(f"object {name} lists a neighbour outside the object")
            if a != b:
                links.add((min(a, b), max(a, b)))
    return WorldObject(name, structure, x0, y0, frozenset(links))


@lru_cache(maxsize=64)
def load_world(file_name: str) -> World:
    """Load a shipped world file (e.g. ``Walker-v0.json``) or a path to one."""
    path = Path(file_name)
    if not path.is_absolute() and not path.exists():
        path = WORLDS_DIR / file_name
    if not path.exists():
        raise WorldError(f"world file not found: {file_name}")
    data = json.loads(path.read_text())
    width, height = int(data["grid_width"]), int(data["grid_height"])
    objects = tuple(_object_from_json(n, o, width) for n, o in data["objects"].items())
    return World(width, height, objects)


def place_robot(world: World, body: np.ndarray, x: int, y: int, name: str = "robot") -> World:
    """Put a body with its bottom-left cell at grid (x, y); refuse overlap with the world."""
    try:
        return world.with_object(make_object(name, body, x, y))
    except WorldError as exc:
        raise WorldError(f"body does not fit at the task's anchor ({x}, {y}): {exc}") from None
