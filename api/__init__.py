"""The REST coordinator (FastAPI): runs over REST, live progress over SSE, the dashboard at ``/``.

``create_app(Settings(...))`` builds the app (:mod:`api.main`; docs/api-contract.md); ``serve(settings)``
runs it on uvicorn (``aiea serve``, or ``python -m api.serve``: the same flags, :mod:`api.settings`).
Imports point downward only: api -> workers -> aiea_service.
"""

from typing import Any

__all__ = ["Settings", "create_app", "serve"]


def __getattr__(name: str) -> Any:
    # Lazy, so that `python -m api.serve` does not find api.serve imported before it runs.
    if name == "create_app":
        from .main import create_app

        return create_app
    if name == "serve":
        from .serve import serve

        return serve
    if name == "Settings":
        from .settings import Settings

        return Settings
    raise AttributeError(f"module 'api' has no attribute {name!r}")
