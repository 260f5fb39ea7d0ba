"""Study reports under ``<archive>/reports/<name>/``: the list (``GET /api/reports``) and their files.

Report files are served from the dashboard's origin: whatever a page (or an SVG) holds, it runs no script,
loads nothing but the report's own files and cannot be framed; nothing is content-sniffed. Only regular
files inside reports/ are served (no symlinks: queries.report_path).
"""

from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse

from aiea_service.archive import InvalidNameError, check_name

from .. import queries
from ..deps import ArchiveRoot
from ..models import Report

router = APIRouter(tags=["meta"])  # under /api
files = APIRouter()  # /reports/{name}/{file}, beside the dashboard

REPORT_SUFFIXES = {".md": "text/markdown; charset=utf-8", ".html": "text/html; charset=utf-8", ".png": "image/png",
                   ".json": "application/json", ".svg": "image/svg+xml", ".csv": "text/csv; charset=utf-8",
                   ".txt": "text/plain; charset=utf-8"}
REPORT_HEADERS = {"Content-Security-Policy": "default-src 'none'; img-src 'self'; style-src 'unsafe-inline'; "
                                             "base-uri 'none'; form-action 'none'; frame-ancestors 'none'",
                  "X-Content-Type-Options": "nosniff"}


@router.get("/reports", operation_id="list_reports", response_model=list[Report])
def list_reports(root: ArchiveRoot) -> list[dict]:
    """Study reports under ``<archive>/reports/<name>/``: ``url`` is its report.html, else its report.md."""
    return queries.reports(root)


@files.get("/reports/{name}/{file}", include_in_schema=False)
def report_file(name: str, file: str, root: ArchiveRoot) -> FileResponse:
    try:
        check_name(name, "report name")
        check_name(file, "file name")
    except InvalidNameError:
        raise HTTPException(404, "no such report file") from None
    media = REPORT_SUFFIXES.get(Path(file).suffix.lower())
    path = queries.report_path(root, name, file)
    if media is None or path is None:
        raise HTTPException(404, "no such report file")
    return FileResponse(path, media_type=media, headers=REPORT_HEADERS)
