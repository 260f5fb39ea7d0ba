"""Who may change things: one bearer token for every POST; reads stay open.

The token comes from ``--token`` / ``AIEA_API_TOKEN`` (:mod:`api.settings`) or is generated at start
(``aiea serve`` prints it in the dashboard URL). Comparison is constant-time so response timing says
nothing about how much of a guess was right. Event streams accept a token (``?token=``, since a
browser's EventSource cannot send headers) but do not check it: they are reads, and a stale token in a
page must not cut it off from live updates.
"""

from __future__ import annotations

import secrets

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

bearer = HTTPBearer(auto_error=False, description="the token `aiea serve` prints (or AIEA_API_TOKEN)")


def resolve_token(token: str | None = None) -> str:
    """The configured token (Settings.token: the flag, else ``$AIEA_API_TOKEN``), else a fresh random one."""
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
