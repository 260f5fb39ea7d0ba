"""A run's stored rows: evaluations (paged), the best design, per-generation statistics, the Parquet download."""

from typing import Literal

from fastapi import APIRouter, HTTPException, Query, Response

from .. import queries
from ..deps import ReaderDep
from ..errors import responses
from ..models import Best, EvaluationPage, GenerationStats

router = APIRouter(prefix="/runs/{run_id}", tags=["runs"])


@router.get("/evaluations", operation_id="list_evaluations", response_model=EvaluationPage,
            responses=responses(404))
def list_evaluations(reader: ReaderDep, kind: Literal["real", "surrogate", "audit"] | None = None,
                     generation: int | None = Query(None, ge=0, le=2**31 - 1),
                     offset: int = Query(0, ge=0), limit: int = Query(100, ge=1, le=1000),
                     sort: Literal[queries.SORT_KEYS] = "candidate_id",
                     order: Literal["asc", "desc"] = "asc") -> dict:
    """Rows of the run (every candidate, real or surrogate), filtered, sorted and paged."""
    return queries.evaluation_page(reader, kind=kind, generation=generation, offset=offset, limit=limit,
                                   sort=sort, order=order)


@router.get("/best", operation_id="get_best", response_model=Best, responses=responses(404))
def get_best(reader: ReaderDep) -> dict:
    best = queries.best_design(reader)
    if best is None:
        raise HTTPException(404, f"run {reader.run_id!r} has no successful real evaluation yet")
    return best


@router.get("/generations", operation_id="list_generations", response_model=list[GenerationStats],
            responses=responses(404))
def list_generations(reader: ReaderDep) -> list[dict]:
    return queries.generation_stats(reader)


@router.get("/archive.parquet", operation_id="download_archive", response_class=Response, responses={
    200: {"description": "every evaluation row of the run as one Parquet file",
          "content": {"application/vnd.apache.parquet": {"schema": {"type": "string", "format": "binary"}}}},
    **responses(404)})
def download_archive(reader: ReaderDep) -> Response:
    data = queries.archive_parquet(reader)
    return Response(data, media_type="application/vnd.apache.parquet",
                    headers={"Content-Disposition": f'attachment; filename="{reader.run_id}.parquet"'})
