"""``GET /api/tasks``: the task catalogue."""

from functools import cache

from fastapi import APIRouter

from ..models import TaskInfo

router = APIRouter(tags=["meta"])


@cache
def catalogue() -> tuple[dict, ...]:
    from aiea_service.tasks import TASKS

    return tuple({"id": t.id, "difficulty": t.difficulty, "max_steps": t.max_steps, "budget": t.budget}
                 for t in TASKS.values())


@router.get("/tasks", operation_id="list_tasks", response_model=list[TaskInfo])
async def list_tasks() -> list[dict]:
    """Async over a catalogue built once: answered from the event loop, never behind busy worker threads."""
    return [dict(t) for t in catalogue()]
