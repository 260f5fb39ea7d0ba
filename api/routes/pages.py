"""The dashboard (``/``) and the API reference (``/docs``), both our own pages: no CDN script runs on the
origin that holds the token (FastAPI's /docs and /redoc would load Swagger UI / ReDoc from one)."""

from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse

STATIC = Path(__file__).resolve().parent.parent / "static"

router = APIRouter(include_in_schema=False)


@router.get("/")
def index() -> FileResponse:
    page = STATIC / "index.html"
    if not page.is_file():
        raise HTTPException(404, "the dashboard is not installed (api/static/index.html is missing)")
    return FileResponse(page, media_type="text/html; charset=utf-8")


@router.get("/docs")
def api_docs() -> FileResponse:
    """The API reference, rendered from /openapi.json by our own script (no CDN)."""
    return FileResponse(STATIC / "docs.html", media_type="text/html; charset=utf-8")
