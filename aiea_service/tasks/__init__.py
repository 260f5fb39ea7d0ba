"""EvoGym tasks: catalogue (pure data) and the batched task runner."""

from .catalogue import TASKS, UnknownTaskError, get_task
from .spec import TaskSpec

__all__ = ["TASKS", "TaskSpec", "UnknownTaskError", "get_task"]
