"""The routes, one module per resource; :data:`api_router` holds those under ``/api``.

health, tasks, bodies, algorithms, estimate and presets (meta) · runs (launch, list, read, cancel, resume) · evaluations (a run's rows, best,
generations, Parquet) · export (a design's files, zipped) · frames (a design's animation) · events (SSE) · reports; and beside ``/api``: report
files and the pages (dashboard, /docs). docs/api-contract.md is the contract they keep.
"""

from fastapi import APIRouter

from . import algorithms, bodies, estimate, evaluations, events, export, frames, health, pages, reports, runs, tasks

api_router = APIRouter(prefix="/api")
for module in (health, tasks, bodies, algorithms, estimate, runs, evaluations, export, frames, events, reports):
    api_router.include_router(module.router)

site_router = APIRouter()  # outside /api and the OpenAPI document
site_router.include_router(reports.files)
site_router.include_router(pages.router)

__all__ = ["api_router", "site_router"]
