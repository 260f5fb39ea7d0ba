"""``POST /api/estimate`` (a run config's estimated CPU and wall time) and ``GET /api/presets`` (quick, paper).

The launch form shows both before a run starts. The estimate is the study estimator's cost model
(aiea_service.study.estimate.estimate_run): instant, no measurement. It changes nothing, so it needs no token.
"""

from typing import Annotated

from fastapi import APIRouter, Body
from pydantic import BaseModel

from aiea_service.config import RunConfig
from aiea_service.presets import PRESET_FIELDS, RUN_PRESETS
from aiea_service.study.estimate import estimate_run

from ..deps import SettingsDep
from ..errors import responses

router = APIRouter(tags=["meta"])


class Estimate(BaseModel):
    task: str
    algorithm: str
    trainings: int
    ppo_updates: int
    budget: int
    cpu_minutes: float
    wall_minutes: float
    engine: str
    cost_source: str
    text: str


class Preset(BaseModel):
    name: str
    description: str
    fields: dict
    estimate: Estimate | None = None


@router.post("/estimate", operation_id="estimate_run", response_model=Estimate, responses=responses(400, 413))
def estimate(settings: SettingsDep, config: Annotated[RunConfig, Body(examples=[
        {"task": "Walker-v0", "algorithm": "aiea", "pop_size": 8, "max_evals": 16, "ppo_updates": 20}])]) -> dict:
    """Estimated CPU and wall-clock minutes of the run ``config`` describes (nothing is started)."""
    return estimate_run(config, cores=settings.ray_cpus)


@router.get("/presets", operation_id="list_presets", response_model=list[Preset])
def presets(settings: SettingsDep, task: str = "Walker-v0") -> list[dict]:
    """The launch form's presets (``aiea run --preset``), each with its estimate for ``task`` (if known)."""
    out = []
    for name, p in RUN_PRESETS.items():
        fields = {k: (list(p[k]) if isinstance(p[k], tuple) else p[k]) for k in PRESET_FIELDS}
        try:
            est = estimate_run(RunConfig(task=task, **fields), cores=settings.ray_cpus)
        except ValueError:  # an unknown task: the presets without their estimates
            est = None
        out.append({"name": name, "description": p["description"], "fields": fields, "estimate": est})
    return out
