"""Who may change things: one bearer token for every POST; reads stay open.

The token comes from ``AIEA_API_TOKEN`` or is generated at start (``aiea serve`` prints it in the
dashboard URL). Comparison is constant-time so response timing says nothing about how much of a
guess was right. Event streams accept a token (``?token=``, since a browser's EventSource cannot
send headers) but do not check it: they are reads, and a stale token in a page must not cut it
off from live updates.
"""

from __future__ import annotations

import ipaddress
import os
import secrets

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

TOKEN_ENV = "AIEA_API_TOKEN"
HOSTS_ENV = "AIEA_ALLOWED_HOSTS"
LOOPBACK_NAMES = ("localhost", "localhost.localdomain", "ip6-localhost")
OPEN_PATHS = ("/api/health",)  # probes (Kubernetes sends the pod IP or any name) and nothing to rebind for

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


# --------------------------------------------------------------------------- Host header (DNS rebinding)

def allowed_hosts(names=(), environ=None) -> tuple[str, ...]:
    """Host names accepted besides IP literals: loopback names, ``names`` (``--allowed-host``, repeatable)
    and ``$AIEA_ALLOWED_HOSTS`` (comma-separated). ``*.example.org`` matches its subdomains; ``*`` any name."""
    env = os.environ if environ is None else environ
    extra = [n for n in (env.get(HOSTS_ENV) or "").split(",")]
    return tuple(dict.fromkeys(n.strip().lower().rstrip(".") for n in (*LOOPBACK_NAMES, *names, *extra)
                               if n and n.strip()))


def host_name(header: str) -> str | None:
    """The name in a Host header without its port (``[::1]:8000`` -> ``::1``); None if malformed."""
    h = header.strip().lower()
    if h.startswith("["):
        end = h.find("]")
        if end < 0 or (h[end + 1:] and not h[end + 1:].startswith(":")):
            return None
        return h[1:end]
    name, _, port = h.partition(":")
    if port and not port.isdigit():
        return None
    return name.rstrip(".") or None


def host_allowed(header: str | None, allowed: tuple[str, ...]) -> bool:
    name = host_name(header or "")
    if name is None:
        return False
    try:
        ipaddress.ip_address(name)  # an IP literal cannot be rebound by someone else's DNS
        return True
    except ValueError:
        pass
    for a in allowed:
        if a == "*" or name == a or (a.startswith("*.") and name.endswith(a[1:])):
            return True
    return False


class HostCheck:
    """ASGI middleware refusing requests whose Host header names a host not allowed (400, JSON).

    A page on some other site whose DNS name is made to point at 127.0.0.1 (DNS rebinding) sends
    that name as Host: refused. IP literals and the allowed names pass; ``/api/health`` is open
    so that probes work whatever Host they send.
    """

    def __init__(self, app, allowed: tuple[str, ...]):
        self.app = app
        self.allowed = allowed

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] not in ("http", "websocket") or scope.get("path") in OPEN_PATHS:
            return await self.app(scope, receive, send)
        header = dict(scope.get("headers") or ()).get(b"host", b"").decode("latin-1")
        if host_allowed(header, self.allowed):
            return await self.app(scope, receive, send)
        from fastapi.responses import JSONResponse

        response = JSONResponse({"detail": "this Host is not allowed: start `aiea serve` with --allowed-host NAME "
                                           "(or AIEA_ALLOWED_HOSTS) to serve under that name"}, status_code=400)
        await response(scope, receive, send)


# --------------------------------------------------------------------------- response headers

PAGE_CSP = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
            "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'")
COMMON_HEADERS = [(b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer")]


class SecurityHeaders:
    """Every response: ``nosniff`` and ``Referrer-Policy: no-referrer``; every HTML page without a CSP of its
    own (the dashboard, /docs): a CSP of same-origin scripts only that also forbids framing."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                headers = list(message.get("headers") or [])
                names = {k.lower() for k, _ in headers}
                headers += [(k, v) for k, v in COMMON_HEADERS if k not in names]
                ctype = dict(headers).get(b"content-type", b"")
                if ctype.startswith(b"text/html") and b"content-security-policy" not in names:
                    headers.append((b"content-security-policy", PAGE_CSP.encode()))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)
