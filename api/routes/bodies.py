"""``POST /api/bodies/validate``: is a hand-drawn body a valid robot (for a task)?"""

from typing import Annotated, Any

from fastapi import APIRouter, Body

from aiea_service.body import ACTUATORS, BodyError, actuator_count, as_body

from ..deps import WRITE
from ..errors import responses
from ..models import BodyCheck, BodyValidation

router = APIRouter(tags=["meta"])

BODY_EXAMPLE = {"body": [[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]],
                "task": "Walker-v0"}


@router.post("/bodies/validate", operation_id="validate_body", response_model=BodyValidation, dependencies=WRITE,
             responses=responses(400, 401, 413))
def validate_body(check: Annotated[BodyCheck, Body(examples=[BODY_EXAMPLE])]) -> dict:
    """Invalid bodies are ``valid: false`` with the reason; only a malformed request is a 422."""
    from aiea_service.tasks import get_task
    from aiea_service.tasks.replay import InputError, check_body_fits, robot_points

    out: dict[str, Any] = {"valid": False, "error": None,
                           "actuators": sum(v in ACTUATORS for row in check.body for v in row)}
    try:
        body = as_body(check.body)
    except (BodyError, ValueError, OverflowError) as exc:
        return out | {"error": str(exc)}
    if check.task is not None:
        spec = get_task(check.task)
        try:
            check_body_fits(spec, body)
        except InputError as exc:
            return out | {"error": str(exc)}
        out |= {"obs_dim": spec.obs_dim(robot_points(body)), "act_dim": actuator_count(body)}
    return out | {"valid": True}
