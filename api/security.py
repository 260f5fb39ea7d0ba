"""Who may change things: one bearer token for every POST; reads stay open.

The token comes from ``--token`` / ``AIEA_API_TOKEN`` (:mod:`api.settings`) or is generated at start
(``aiea serve`` prints it in the dashboard URL). Comparison is constant-time so response timing says
nothing about how much of a guess was right. Event streams accept a token (``?token=``, since a
browser's EventSource cannot send headers) but do not check it: they are reads, and a stale token in a
page must not cut it off from live updates.
"""

from __future__ import annotations

import math
import secrets
import threading
import time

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


WINDOW_S = 60.0
MAX_CLIENTS = 10_000  # client addresses remembered (the full ones are dropped first beyond it)


class AuthThrottle:
    """Failed token checks allowed per client address and in all, per minute (token buckets).

    A client (or everyone, for the global bucket) that has used its allowance gets 429 with
    ``Retry-After`` *before* its token is compared, a right one included: otherwise a guesser would
    still learn which guess was right. The allowance refills continuously (``per_client`` per minute).
    """

    def __init__(self, per_client: int = 10, total: int = 100, window_s: float = WINDOW_S):
        self.per_client, self.total, self.window_s = per_client, total, window_s
        self._clients: dict[str, tuple[float, float]] = {}  # address -> (tokens, at)
        self._all: tuple[float, float] = (float(total), time.monotonic())
        self._lock = threading.Lock()

    def _level(self, bucket: tuple[float, float], size: int, now: float) -> float:
        tokens, at = bucket
        return min(float(size), tokens + (now - at) * size / self.window_s)

    def wait_s(self, client: str) -> float:
        """0 if ``client`` may try a token now, else the seconds until it may."""
        now = time.monotonic()
        with self._lock:
            mine = self._level(self._clients.get(client, (float(self.per_client), now)), self.per_client, now)
            everyone = self._level(self._all, self.total, now)
        waits = [(1 - level) * self.window_s / size for level, size in ((mine, self.per_client),
                                                                        (everyone, self.total)) if level < 1]
        return max(waits, default=0.0)

    def failed(self, client: str) -> None:
        now = time.monotonic()
        with self._lock:
            mine = self._level(self._clients.get(client, (float(self.per_client), now)), self.per_client, now)
            self._clients[client] = (max(0.0, mine - 1), now)
            self._all = (max(0.0, self._level(self._all, self.total, now) - 1), now)
            if len(self._clients) > MAX_CLIENTS:  # forget the clients whose allowance has refilled
                self._clients = {k: v for k, v in self._clients.items()
                                 if self._level(v, self.per_client, now) < self.per_client}


def client_address(request: Request) -> str:
    return request.client.host if request.client else "?"


def require_token(request: Request, credentials: HTTPAuthorizationCredentials | None = Depends(bearer)) -> None:
    """Dependency of every mutating operation: 401 unless ``Authorization: Bearer <token>`` matches; 429 once
    a client (or all clients together) failed too often (:class:`AuthThrottle`)."""
    throttle: AuthThrottle | None = getattr(request.app.state, "auth_throttle", None)
    client = client_address(request)
    if throttle is not None and credentials is not None:
        wait = throttle.wait_s(client)
        if wait > 0:
            raise HTTPException(429, "too many failed token checks; wait before trying again",
                                headers={"Retry-After": str(max(1, math.ceil(wait)))})
    if credentials is None or not token_matches(credentials.credentials, request.app.state.token):
        reason = "missing" if credentials is None else "wrong"
        if throttle is not None and credentials is not None:
            throttle.failed(client)
        raise HTTPException(401, f"{reason} API token: send 'Authorization: Bearer <token>' with the token "
                                 "`aiea serve` printed (or AIEA_API_TOKEN)",
                            headers={"WWW-Authenticate": "Bearer"})
