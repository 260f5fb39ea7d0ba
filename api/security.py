"""Who may change things: one bearer token for every POST; reads stay open.

The token comes from ``AIEA_API_TOKEN`` or is generated at start (``aiea serve`` prints it in the
dashboard URL). Comparison is constant-time so response timing says nothing about how much of a
guess was right. Event streams accept a token (``?token=``, since a browser's EventSource cannot
send headers) but do not check it: they are reads, and a stale token in a page must not cut it
off from live updates.
"""

from __future__ import annotations

import os
import secrets

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

TOKEN_ENV = "AIEA_API_TOKEN"

bearer = HTTPBearer(auto_error=False, description="the token `aiea serve` prints (or AIEA_API_TOKEN)")


def resolve_token(token: str | None = None) -> str:
    """The explicit token, else ``$AIEA_API_TOKEN``, else a fresh random one."""
    token = token or os.environ.get(TOKEN_ENV, "").strip()
    return token or secrets.token_urlsafe(24)


def token_matches(given: str | None, expected: str) -> bool:
    if not given:
        return False
    return secrets.compare_digest(given.encode("utf-8", "surrogateescape"), expected.encode("utf-8"))


def require_token(request: Request, credentials: HTTPAuthorizationCredentials | None = Depends(bearer)) -> None:
    """Dependency of every mutating operation: 401 unless ``Authorization: Bearer <token>`` matches."""
    if credentials is None or not token_matches(credentials.credentials, request.app.state.token):
        reason = "missing" if credentials is None else "wrong"
        raise HTTPException(401, f"{reason} API token: send 'Authorization: Bearer <token>' with the token "
                                 "`aiea serve` printed (or AIEA_API_TOKEN)",
                            headers={"WWW-Authenticate": "Bearer"})


class BodyTooLarge(HTTPException):
    def __init__(self, limit: int):
        super().__init__(413, f"request body larger than {limit} bytes")


class BodyLimit:
    """ASGI middleware bounding request bodies (a RunConfig is far below 1 KiB): 413 with a JSON detail.

    A declared Content-Length over the limit is refused before the app runs; a chunked body is
    counted as it is read, and the HTTPException raised mid-read gets the app's usual JSON error.
    """

    def __init__(self, app, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        declared = dict(scope.get("headers") or ()).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > self.max_bytes):
            from fastapi.responses import JSONResponse

            response = JSONResponse({"detail": f"request body larger than {self.max_bytes} bytes"}, status_code=413)
            return await response(scope, receive, send)
        seen = 0

        async def counted():
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise BodyTooLarge(self.max_bytes)
            return message

        await self.app(scope, counted, send)
