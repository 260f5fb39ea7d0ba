"""``GET /api/algorithms``: the algorithm registry (aiea_service/evolution/registry.py) as the
dashboard reads it: its launch form and run filter list these instead of their own.

Open like every GET route (read-only, no token).
"""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel, Field

from aiea_service.evolution.registry import ALGORITHMS

router = APIRouter(tags=["meta"])


class AlgorithmInfo(BaseModel):
    name: str = Field(description="the RunConfig.algorithm value")
    label: str = Field(description="as the paper and the study report write it")
    summary: str
    uses_surrogate: bool = Field(description="ranks candidates with a model (audits measure it)")
    audit_scores: str | None = Field(description="what its candidates are ranked by (inheritance | forest | gp | "
                                                 "another model's name); null: no model")
    variants: list[str] = Field(description="its RunConfig.variant values, the default first")
    colour: str = Field(description="#rrggbb: its line in the dashboard's charts and the study report's figures",
                        pattern="^#[0-9a-fA-F]{6}$")


@router.get("/algorithms", operation_id="list_algorithms", response_model=list[AlgorithmInfo])
def list_algorithms() -> list[dict]:
    """Every algorithm a run can use, in the registry's order."""
    return [{"name": a.name, "label": a.label, "summary": a.summary, "uses_surrogate": a.uses_surrogate,
             "audit_scores": a.audit_scores, "variants": list(a.variants), "colour": a.colour}
            for a in ALGORITHMS.values()]
