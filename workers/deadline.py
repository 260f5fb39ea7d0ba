"""Deadlines for Ray tasks: wait on a set of ObjectRefs, cancel and resubmit the ones that overrun.

Why: Ray re-runs a task whose node it declared dead, but a task whose node is only *cut off*
(a partition, a flapping link) can hang its caller much longer: the reply travels on a gRPC
connection that Ray gives up on only after its keep-alive (minutes), and a node that comes
back before the node-death timeout is never declared dead. A first try here stood still for
5 min 11 s after a 45 s cut. A training is a pure function of its request, so running it again
elsewhere gives the same result: after a deadline derived from the measured time per unit of
work (a PPO update), the attempt is cancelled and the work submitted again.

- :class:`Deadlines` is generic: a *key* (one request, or a group of them), a ``submit()``
  callable that starts the work and returns its ObjectRef, and the work's size in *units*.
- The rate (seconds per unit) is learnt from finished work (:meth:`Deadlines.observe`, the
  task's own run time, queueing excluded); until something has finished there is no deadline.
- An item may start only after those ahead of it: its deadline allows
  ``ceil((ahead + 1) / slots)`` waves of ``factor x units x rate``, plus ``slack_s`` (a cold
  worker's start-up: imports, Taichi).
- **Exactly once**: :meth:`Deadlines.wait` hands back each key once, with the ref of its
  current attempt; a cancelled attempt's ref is dropped, so a late result from it is never read.
- A finished attempt's result is fetched in a background thread before its key is handed back
  (then ``ray.get`` is local and quick); a fetch that outlasts the deadline (the result sits on
  a node behind a partition) is overdue like a running attempt.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass

logger = logging.getLogger(__name__)


@dataclass
class _Item:
    submit: Callable[[], object]
    units: float
    ref: object
    started: float  # when this attempt was submitted
    ahead: int  # items pending when it was submitted
    attempts: int = 1
    fetch: _Fetch | None = None  # the attempt finished; its result is being fetched


class _Fetch:
    """``ray.wait(fetch_local=True)`` in a daemon thread: a fetch from an unreachable node may
    block for minutes, and must neither hold up the others nor keep the process from exiting."""

    def __init__(self, ref):
        self.done = threading.Event()
        threading.Thread(target=self._run, args=(ref,), name="deadline-fetch", daemon=True).start()

    def _run(self, ref) -> None:
        import ray

        try:
            ray.wait([ref], num_returns=1, timeout=None, fetch_local=True)
        except Exception:  # the caller's ray.get reports it
            pass
        finally:
            self.done.set()


class Deadlines:
    """Pending Ray work with per-item deadlines.

    :param factor: how many times the expected run time an attempt may take.
    :param slack_s: added to every deadline (worker start-up, a busy machine).
    :param max_resubmits: per key; after that it is waited for without a deadline.
    :param slots: items that can run at once (the cluster's slots for this kind of work).
    """

    def __init__(self, *, factor: float = 3.0, slack_s: float = 30.0, max_resubmits: int = 2, slots: int = 1,
                 clock: Callable[[], float] = time.monotonic):
        self.factor, self.slack_s, self.max_resubmits = float(factor), float(slack_s), int(max_resubmits)
        self.slots = max(1, int(slots))
        self.clock = clock
        self.rate: float | None = None  # seconds per unit, the slowest recently measured
        self.resubmits = 0
        self._items: dict[Hashable, _Item] = {}
        self._recent: list[float] = []

    @classmethod
    def from_env(cls, environ=None) -> Deadlines:
        """``AIEA_DEADLINE_FACTOR`` (default 3; 0 turns deadlines off) and ``AIEA_DEADLINE_SLACK_S`` (30)."""
        env = os.environ if environ is None else environ
        return cls(factor=float(env.get("AIEA_DEADLINE_FACTOR", 3.0)), slack_s=float(env.get("AIEA_DEADLINE_SLACK_S", 30.0)))

    # -- bookkeeping ---------------------------------------------------------------------------
    def add(self, key: Hashable, submit: Callable[[], object], units: float = 1.0) -> object:
        """Submit ``key``'s work now; returns its ObjectRef."""
        if key in self._items:
            raise ValueError(f"{key!r} is already pending")
        ref = submit()
        self._items[key] = _Item(submit, float(units), ref, self.clock(), len(self._items))
        return ref

    def observe(self, units: float, seconds: float) -> None:
        """A finished attempt's own run time for ``units`` of work (updates the rate)."""
        if units > 0 and seconds > 0:
            self._recent = (self._recent + [seconds / units])[-16:]
            self.rate = max(self._recent)  # the slowest recent one: a loaded machine must not trip it

    @property
    def pending(self) -> dict[Hashable, object]:
        return {k: it.ref for k, it in self._items.items()}

    def deadline(self, key: Hashable) -> float | None:
        """When ``key``'s current attempt is overdue (clock time), or None (no rate yet / no more resubmits)."""
        it = self._items[key]
        if self.rate is None or self.factor <= 0 or it.attempts > self.max_resubmits:
            return None
        waves = math.ceil((it.ahead + 1) / self.slots)
        return it.started + self.factor * it.units * self.rate * waves + self.slack_s

    # -- waiting -------------------------------------------------------------------------------
    def wait(self, timeout: float = 0.5) -> list[tuple[Hashable, object]]:
        """Resubmit what is overdue, then wait up to ``timeout`` s; returns the finished
        ``(key, ref)`` pairs (each key once; it leaves the pending set)."""
        import ray

        self.enforce()
        if not self._items:
            return []
        # Done = the owner (this process) knows the task finished: fetch_local=False asks nobody
        # else, so the timeout holds. With fetch_local=True a result still on a node behind a
        # partition blocked ray.wait far past its timeout (measured: minutes, deadlines never ran).
        waiting = {it.ref: k for k, it in self._items.items() if it.fetch is None}
        if waiting:
            short = min(timeout, 0.05) if self._fetching() else timeout  # a fetch may end any moment
            done, _ = ray.wait(list(waiting), num_returns=len(waiting), timeout=short, fetch_local=False)
            for ref in done:
                self._items[waiting[ref]].fetch = _Fetch(ref)  # bring the result here, in the background
        elif timeout:
            time.sleep(min(timeout, 0.05))
        out = []
        for key, it in list(self._items.items()):
            if it.fetch is not None and it.fetch.done.is_set():
                del self._items[key]
                out.append((key, it.ref))
        return out

    def _fetching(self) -> bool:
        return any(it.fetch is not None for it in self._items.values())

    def enforce(self) -> list[Hashable]:
        """Cancel and resubmit every overdue attempt; returns their keys."""
        now = self.clock()
        overdue = [k for k, it in self._items.items() if (d := self.deadline(k)) is not None and now > d
                   and not (it.fetch is not None and it.fetch.done.is_set())]
        for key in overdue:
            it = self._items[key]
            _cancel(it.ref)
            logger.warning("deadline: %r ran %.0f s (expected %.1f s x %g units, attempt %d); cancelled and "
                           "resubmitted", key, now - it.started, self.rate, it.units, it.attempts)
            it.ref, it.fetch = it.submit(), None
            it.started, it.attempts = now, it.attempts + 1
            it.ahead = len(self._items) - 1
            self.resubmits += 1
        return overdue

    def cancel_all(self) -> None:
        for it in self._items.values():
            _cancel(it.ref)
        self._items.clear()


def _cancel(ref) -> None:
    import ray

    try:
        ray.cancel(ref, force=True)
    except Exception as exc:  # already finished, or its owner/node is gone: nothing to stop
        logger.debug("cancel of %s: %s", ref, exc)
