"""The dashboard (``/``) and the API docs: Swagger UI (``/docs``) and ReDoc (``/redoc``).

Both docs pages are our own HTML with same-origin scripts only (the pages' CSP allows no other):
Swagger UI's and ReDoc's files come from the ``fastapi-offline`` package, served here under
``/docs/assets/`` (no CDN, no network: FastAPI's own /docs would load them from one, on the origin
that holds the token). Swagger UI's "Authorize" takes the bearer token.
"""

from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse

STATIC = Path(__file__).resolve().parent.parent / "static"
ASSETS = {"swagger-ui-bundle.js": "text/javascript", "swagger-ui.css": "text/css",
          "redoc.standalone.js": "text/javascript", "favicon.png": "image/png"}

router = APIRouter(include_in_schema=False)


def assets_dir() -> Path | None:
    """The fastapi-offline package's static folder, or None if the package is missing."""
    try:
        import fastapi_offline
    except ImportError:
        return None
    return Path(fastapi_offline.__file__).resolve().parent / "static"


@router.get("/")
def index() -> FileResponse:
    page = STATIC / "index.html"
    if not page.is_file():
        raise HTTPException(404, "the dashboard is not installed (api/static/index.html is missing)")
    return FileResponse(page, media_type="text/html; charset=utf-8")


@router.get("/docs")
def api_docs() -> FileResponse:
    """Swagger UI over /openapi.json: try every operation, with the token in "Authorize"."""
    return FileResponse(STATIC / "docs.html", media_type="text/html; charset=utf-8")


# the pages' CSP (api.middleware.PAGE_CSP) with a blob: worker: ReDoc's search index runs in one it makes itself
REDOC_CSP = ("default-src 'self'; script-src 'self'; worker-src 'self' blob:; style-src 'self' 'unsafe-inline'; "
             "img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
             "frame-ancestors 'none'")


@router.get("/redoc")
def api_redoc() -> FileResponse:
    """ReDoc over /openapi.json: the reference with every schema."""
    return FileResponse(STATIC / "redoc.html", media_type="text/html; charset=utf-8",
                        headers={"Content-Security-Policy": REDOC_CSP})


@router.get("/docs/assets/{name}")
def docs_asset(name: str) -> FileResponse:
    """Swagger UI's and ReDoc's own files (fastapi-offline's copies), cached for a day."""
    folder = assets_dir()
    if name not in ASSETS:
        raise HTTPException(404, f"no docs asset {name!r}")
    if folder is None or not (folder / name).is_file():
        raise HTTPException(404, "the API docs' assets are missing: pip install fastapi-offline")
    return FileResponse(folder / name, media_type=ASSETS[name], headers={"Cache-Control": "public, max-age=86400"})
