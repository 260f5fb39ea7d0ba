"""The task catalogue: EvoGym task ids -> TaskSpec."""

from __future__ import annotations

from . import rewards as R
from .spec import TaskSpec

_TASKS = [
    TaskSpec("Walker-v0", "Walker-v0.json", (1, 1), 500, "easy", ("vel_com", "rel_pos"),
             R.walk_to(99), evogym_class="WalkingFlat"),
    TaskSpec("Carrier-v0", "Carrier-v0.json", (1, 1), 500, "easy",
             ("vel_com", "package_rel_com", "package_vel", "rel_pos"), R.carry(3.0), objects=("package",),
             evogym_class="CarrySmallRect"),
]

TASKS: dict[str, TaskSpec] = {t.id: t for t in _TASKS}


class UnknownTaskError(KeyError):
    def __str__(self) -> str:
        return self.args[0]


def get_task(task_id: str) -> TaskSpec:
    try:
        return TASKS[task_id]
    except KeyError:
        raise UnknownTaskError(f"unknown task {task_id!r}; known tasks: {', '.join(TASKS)}") from None
