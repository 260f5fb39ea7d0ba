"""``GET /api/tasks``: the task catalogue."""

from fastapi import APIRouter

from ..models import TaskInfo

router = APIRouter(tags=["meta"])


@router.get("/tasks", operation_id="list_tasks", response_model=list[TaskInfo])
def list_tasks() -> list[dict]:
    from aiea_service.tasks import TASKS

    return [{"id": t.id, "difficulty": t.difficulty, "max_steps": t.max_steps, "budget": t.budget}
            for t in TASKS.values()]
