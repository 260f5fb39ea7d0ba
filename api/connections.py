"""Connection floods: a cap on open connections and a deadline for each request's headers.

uvicorn's h11 protocol has neither: a connection that never sends a request is kept for ever, so
~20,000 silent connections took the coordinator to its descriptor limit (EMFILE), and with it every
other use of a descriptor in the process (archive reads, Ray's health checks). :func:`guarded_protocol`
is uvicorn's own h11 protocol with two additions:

- **a connection cap** (``max_connections``): at the cap, a new connection makes room by closing the
  connection that has been idle longest (connected, or kept alive, without a request in progress:
  the flood's own oldest sockets); only when every connection is busy answering a request is the new
  one turned away, with a one-line ``503`` (``Retry-After``). Descriptors stay bounded whatever
  arrives, and a real client, which sends its request at once, still gets through a flood of
  silent connections (health probes included);
- **a header deadline** (``header_timeout_s``): a connection that has not sent a complete request
  head within it after connecting (or after its previous response, on a kept-alive connection) is
  closed. A request being answered (an event stream, a slow read) is never cut.

:func:`raise_descriptor_limit` lifts the process's soft ``RLIMIT_NOFILE`` to its hard limit at start,
and :func:`connection_cap` keeps the cap well below what is left, so the archive and Ray always have
descriptors to work with.
"""

from __future__ import annotations

import asyncio
import logging
import resource
from collections import OrderedDict

from uvicorn.protocols.http.h11_impl import H11Protocol

logger = logging.getLogger(__name__)

FULL = (b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: text/plain\r\nretry-after: 1\r\n"
        b"connection: close\r\ncontent-length: 32\r\n\r\ntoo many connections; try again\n")
RESERVED_FDS = 512  # descriptors kept for everything but client connections (archive, Ray, logs)


def raise_descriptor_limit() -> int:
    """Raise the soft limit on open files to the hard limit (where allowed); returns the soft limit now."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = hard if hard != resource.RLIM_INFINITY else max(soft, 1 << 20)
    if soft < target:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError):
            pass
    return soft


def connection_cap(wanted: int, soft_limit: int | None = None) -> int:
    """``wanted``, lowered so that :data:`RESERVED_FDS` descriptors stay free (at least 16 connections)."""
    if soft_limit is None:
        soft_limit = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    return max(16, min(wanted, soft_limit - RESERVED_FDS))


def guarded_protocol(max_connections: int, header_timeout_s: float) -> type[H11Protocol]:
    """uvicorn's h11 protocol with a connection cap and a header deadline (``uvicorn.Config(http=...)``)."""

    idle: OrderedDict[GuardedH11Protocol, None] = OrderedDict()  # waiting for a request head, oldest first

    class GuardedH11Protocol(H11Protocol):
        refused = 0  # connections turned away at the cap (benchmarks read it)
        evicted = 0  # idle connections closed to make room

        def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
            super().connection_made(transport)
            self._deadline: asyncio.TimerHandle | None = None
            self._armed_for = None
            while len(self.connections) > max_connections and idle:
                oldest, _ = idle.popitem(last=False)  # the flood's oldest silent socket makes room
                GuardedH11Protocol.evicted += 1
                oldest._disarm()
                oldest.transport.close()
                self.connections.discard(oldest)  # its connection_lost comes later; the room is made now
            if len(self.connections) > max_connections:  # every other connection is answering a request
                GuardedH11Protocol.refused += 1
                transport.write(FULL)
                transport.close()
                return
            self._arm()

        def __hash__(self) -> int:
            return id(self)

        def _arm(self) -> None:
            self._disarm()
            self._armed_for = self.cycle  # the cycle (None or finished) that was current when armed
            self._deadline = self.loop.call_later(header_timeout_s, self._expired)
            idle[self] = None

        def _disarm(self) -> None:
            idle.pop(self, None)
            if getattr(self, "_deadline", None) is not None:
                self._deadline.cancel()
                self._deadline = None

        def _expired(self) -> None:
            self._deadline = None
            busy = self.cycle is not None and self.cycle is not self._armed_for or \
                (self.cycle is not None and not self.cycle.response_complete)
            if busy or self.transport.is_closing():
                idle.pop(self, None)
                return  # a request is being answered: it is not an idle connection
            idle.pop(self, None)
            self.transport.close()

        def data_received(self, data: bytes) -> None:
            super().data_received(data)
            if self._deadline is not None and self.cycle is not self._armed_for:
                self._disarm()  # a complete request head arrived: the deadline is met

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if not self.transport.is_closing() and (self.cycle is None or self.cycle.response_complete):
                self._arm()  # kept alive: the next request's head has the same deadline

        def connection_lost(self, exc: Exception | None) -> None:
            self._disarm()
            super().connection_lost(exc)

    return GuardedH11Protocol
