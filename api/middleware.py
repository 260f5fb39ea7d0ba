"""ASGI middleware of the coordinator: the Host check (DNS rebinding), security headers, the body-size limit.

Plain ASGI classes (not ``BaseHTTPMiddleware``) so that event streams pass through unbuffered;
:func:`api.main.create_app` stacks them with the Host check outermost.
"""

from __future__ import annotations

import ipaddress

from fastapi import HTTPException
from fastapi.responses import JSONResponse

LOOPBACK_NAMES = ("localhost", "localhost.localdomain", "ip6-localhost")
OPEN_PATHS = ("/api/health",)  # probes (Kubernetes sends the pod IP or any name) and nothing to rebind for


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

def allowed_hosts(names=()) -> tuple[str, ...]:
    """Host names accepted besides IP literals: loopback names and ``names`` (Settings.allowed_hosts:
    ``--allowed-host``, ``$AIEA_ALLOWED_HOSTS``). ``*.example.org`` matches its subdomains; ``*`` any name."""
    return tuple(dict.fromkeys(n.strip().lower().rstrip(".") for n in (*LOOPBACK_NAMES, *names) if n and n.strip()))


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
