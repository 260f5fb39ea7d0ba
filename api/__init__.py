"""The REST coordinator (FastAPI): runs over REST, live progress over SSE, the dashboard at ``/``.

``create_app(archive_root, ...)`` builds the app (docs/api-contract.md); ``serve(...)`` runs it on
uvicorn (``aiea serve``, or ``python -m api.serve --host H --port P --archive DIR``). Imports point
downward only: api -> workers -> aiea_service.
"""

from typing import Any

__all__ = ["create_app", "serve"]


def __getattr__(name: str) -> Any:
    # Lazy, so that `python -m api.serve` does not find api.serve imported before it runs.
    if name == "create_app":
        from .app import create_app

        return create_app
    if name == "serve":
        from .serve import serve

        return serve
    raise AttributeError(f"module 'api' has no attribute {name!r}")
