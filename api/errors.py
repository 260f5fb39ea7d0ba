"""The app's exception handlers: damaged archive data as a JSON 409 naming the file, 422s in strict JSON,
a shortage of the moment (no descriptors or disk left) as 503 + Retry-After.

Errors never carry machine paths or source lines (docs/api-contract.md); the server log has the full text.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import anyio
import pyarrow as pa
from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from aiea_service.archive import ArchiveError, RunReader
from aiea_service.archive.manifest import transient_os_error

from . import queries
from .models import ErrorDetail

logger = logging.getLogger(__name__)


DAMAGED_STATUS = 409  # the run's state (its files) forbids the operation; the server is fine: not a 5xx
BUSY_RETRY_S = 5


class AsciiJSONResponse(JSONResponse):
    """JSON with every non-ASCII character escaped: a lone surrogate echoed from a request (``"\\ud800"`` in a
    JSON body) is then valid JSON instead of a UnicodeEncodeError inside the error handler."""

    def render(self, content: Any) -> bytes:
        import json

        return json.dumps(content, ensure_ascii=True, allow_nan=False, separators=(",", ":")).encode("ascii")


def damaged(request: Request, exc: BaseException) -> JSONResponse:
    """A run's folder could not be read: JSON 409 naming the bad file (no machine path); the server log has
    the full error. Other runs are not affected."""
    root = request.app.state.settings.archive
    run_id = request.path_params.get("run_id")
    logger.error("damaged data on %s: %s", request.url.path, exc)
    where = None
    if run_id is not None:
        try:
            where = queries.damage_of(RunReader(run_id, root), exc)
        except ArchiveError:
            pass
    detail = (f"run {run_id!r} is damaged: {where}" if where else
              f"the archive could not be read: {queries.scrub(str(exc), root)}")
    return JSONResponse({"detail": detail}, status_code=DAMAGED_STATUS)


async def _damaged(request: Request, exc: Exception) -> JSONResponse:
    if transient_os_error(exc):  # an Arrow IOError of the moment (EMFILE) is no damage
        return await _busy(request, exc)
    return await anyio.to_thread.run_sync(damaged, request, exc)  # reading the folder again blocks


async def _os_error(request: Request, exc: OSError) -> JSONResponse:
    """An OSError that no route handled: a shortage of the moment is a 503 to retry; anything else the run's
    damage when the route names a run, else a logged 500 without paths."""
    if transient_os_error(exc):
        return await _busy(request, exc)
    if request.path_params.get("run_id") is not None:
        return await anyio.to_thread.run_sync(damaged, request, exc)
    logger.error("unexpected OSError on %s: %s", request.url.path, exc)
    return JSONResponse({"detail": "internal error"}, status_code=500)


async def _busy(request: Request, exc: BaseException) -> JSONResponse:
    logger.warning("%s: short of resources right now (%s); answered 503", request.url.path, exc)
    return JSONResponse({"detail": "the coordinator is short of resources right now (open files, memory or disk); "
                                   "try again shortly"}, status_code=503,
                        headers={"Retry-After": str(BUSY_RETRY_S)})


def finite_json(value: Any) -> Any:
    """``value`` with non-finite floats as strings (a 422 echoes the input, and JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(v) for v in value]
    return value


async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's 422 with every value JSON can encode (a body may hold NaN or Infinity, which the error's
    ``input`` echoes)."""
    errors = finite_json(jsonable_encoder(exc.errors(), custom_encoder={float: lambda x: x}))
    ctype = request.headers.get("content-type", "")
    for e in errors:  # a ValueError's context object is not JSON: keep its message only
        if isinstance(e.get("ctx"), dict):
            e["ctx"] = {k: str(v) for k, v in e["ctx"].items()}
        # curl -d without -H: the JSON arrived as form data, and pydantic's own words do not say so
        if e.get("loc") in (["body"], ("body",)) and e.get("type") in ("model_attributes_type", "dict_type") \
                and "json" not in ctype.lower():
            e["msg"] = (f"the body must be JSON sent with 'Content-Type: application/json' (got "
                        f"{ctype.split(';')[0] or 'no Content-Type'}); with curl add -H 'Content-Type: application/json'")
    return AsciiJSONResponse({"detail": errors}, status_code=422)


def add_handlers(app: FastAPI) -> None:
    app.add_exception_handler(ArchiveError, _damaged)
    app.add_exception_handler(pa.ArrowException, _damaged)
    app.add_exception_handler(OSError, _os_error)
    app.add_exception_handler(RequestValidationError, _invalid)


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The OpenAPI ``responses`` of an operation's error codes (``{"detail": ...}`` bodies)."""
    return {c: {"model": ErrorDetail} for c in codes}
