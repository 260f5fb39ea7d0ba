"""A training broker: the generations of several running members trained in shared groups.

A study runs ``concurrent`` members at once, each asking its evaluator for one generation's
trainings at a time. Under the batched PPO engine a group's per-update cost per body falls with
its size (:mod:`.estimate`), and AIEA's late generations train only 1 to 4 bodies. The broker
sits in front of one evaluator: each member gets a facade (:meth:`TrainingBroker.member`) with
the Evaluator protocol's ``evaluate``; calls that arrive within ``window_s`` of each other, or
while the previous batch is still training, are sent to the inner evaluator as one call, whose
own grouping (one task and one PPO settings per group) then trains them together.

What stays as it was for each member:

- **Results.** The learner makes a body's result independent of its companions, group size
  and slot (``control/batched``), so a brokered member's results equal its unbrokered ones.
- **Exactly once.** Requests get batch-unique ids on the way in and their own back on the way
  out; each result goes to its own member only, reported through its own ``progress`` in its
  own thread, once, and its ``evaluate`` returns them in request order.
- **Cancel.** A member whose ``cancel`` event is set stops waiting at once and raises
  ``RunCancelled``; its results still to come are dropped (a resume trains them again, to the
  same results). The batch goes on for the other members.
- **Errors.** A training that fails is a ``failed`` result of its own member; an exception of
  the inner ``evaluate`` (the infrastructure failing) is raised in every member of that batch.

One batch trains at a time (a dispatcher thread), so with an in-process inner evaluator only
one thread ever trains; ``exclusive=True`` also passes ``rollout`` calls through the same lock.
"""

from __future__ import annotations

import dataclasses
import queue
import threading
import time

from ..evolution.evaluator import RealRequest, RealResult, RunCancelled

_DONE = object()


class _Call:
    def __init__(self, requests: list[RealRequest]):
        self.requests = requests
        self.t0 = time.monotonic()
        self.results: queue.Queue = queue.Queue()  # RealResult, then _DONE or an exception
        self.abandoned = False


class TrainingBroker:
    """Coalesces concurrent ``evaluate`` calls of several members into batches for ``inner``."""

    def __init__(self, inner, window_s: float = 0.25, exclusive: bool = False):
        if window_s < 0:
            raise ValueError("window_s must be >= 0")
        self.inner = inner
        self.window_s = window_s
        self.exclusive = exclusive
        self.batches: list[list[int]] = []  # requests per call of each batch sent (for measuring)
        self._cv = threading.Condition()
        self._pending: list[_Call] = []
        self._members = 0
        self._closed = False
        self._inner_lock = threading.Lock()
        self._thread = threading.Thread(target=self._dispatch, name="training-broker", daemon=True)
        self._thread.start()

    def member(self) -> BrokeredEvaluator:
        """An evaluator for one member (the RunManager's ``evaluator_factory`` returns these)."""
        with self._cv:
            if self._closed:
                raise RuntimeError("the training broker is closed")
            self._members += 1
        return BrokeredEvaluator(self)

    def close(self) -> None:
        """Stop the dispatcher (after the batch in flight), then close the inner evaluator."""
        with self._cv:
            self._closed = True
            self._cv.notify_all()
        self._thread.join()
        if hasattr(self.inner, "close"):
            self.inner.close()

    # -- members' side --------------------------------------------------------------------

    def _leave(self) -> None:
        with self._cv:
            self._members -= 1
            self._cv.notify_all()  # the others may all be waiting now: dispatch without the window

    def _submit(self, requests: list[RealRequest]) -> _Call:
        call = _Call(requests)
        with self._cv:
            if self._closed:
                raise RunCancelled("the training broker is closed")
            self._pending.append(call)
            self._cv.notify_all()
        return call

    # -- dispatcher -------------------------------------------------------------------------

    def _take(self) -> list[_Call] | None:
        """The next batch: when every open member has a call waiting, or the oldest waited ``window_s``."""
        with self._cv:
            while True:
                self._pending = [c for c in self._pending if not c.abandoned]
                if self._closed:
                    for c in self._pending:
                        c.results.put(RunCancelled("the training broker is closed"))
                    self._pending = []
                    return None
                if self._pending:
                    left = self._pending[0].t0 + self.window_s - time.monotonic()
                    if left <= 0 or len(self._pending) >= self._members:
                        batch, self._pending = self._pending, []
                        return batch
                    self._cv.wait(timeout=left)
                else:
                    self._cv.wait()

    def _dispatch(self) -> None:
        while (batch := self._take()) is not None:
            self._run(batch)

    def _run(self, batch: list[_Call]) -> None:
        owner: dict[int, tuple[_Call, int]] = {}
        combined = []
        for call in batch:
            for r in call.requests:
                owner[len(combined)] = (call, r.eval_id)
                combined.append(dataclasses.replace(r, eval_id=len(combined)))
        self.batches.append([len(c.requests) for c in batch])

        sent: set[int] = set()

        def route(res: RealResult) -> None:
            if res.eval_id in sent:  # once each (a retried training may report again)
                return
            sent.add(res.eval_id)
            call, eval_id = owner[res.eval_id]
            if not call.abandoned:
                call.results.put(dataclasses.replace(res, eval_id=eval_id))

        try:
            with self._inner_lock:
                for res in self.inner.evaluate(combined, progress=route):
                    route(res)  # any the inner evaluator returned without reporting
        except BaseException as exc:  # the infrastructure failed: every member of the batch hears it
            for call in batch:
                call.results.put(exc)
            return
        for call in batch:
            call.results.put(_DONE)


class BrokeredEvaluator:
    """One member's evaluator: ``evaluate`` through the broker, ``rollout`` straight to the inner one."""

    def __init__(self, broker: TrainingBroker):
        self.broker = broker
        self.cancel = threading.Event()  # the RunManager replaces it with the run's own
        self._open = True

    def evaluate(self, requests: list[RealRequest], progress=None) -> list[RealResult]:
        if not requests:
            return []
        if self.cancel.is_set():
            raise RunCancelled("cancelled")
        call = self.broker._submit(list(requests))
        got: dict[int, RealResult] = {}
        while True:
            try:
                item = call.results.get(timeout=0.1)
            except queue.Empty:
                item = None
            if self.cancel.is_set():
                call.abandoned = True  # what is still to come is dropped; the batch goes on for the others
                raise RunCancelled("cancelled")
            if item is None:
                continue
            if item is _DONE:
                break
            if isinstance(item, BaseException):
                raise item
            if item.eval_id not in got:  # once each
                got[item.eval_id] = item
                if progress is not None:
                    progress(item)
        return [got[r.eval_id] for r in requests]

    def rollout(self, task: str, bodies: list, actions: list, on_short: str = "stop", seeds=None):
        if self.broker.exclusive:
            with self.broker._inner_lock:
                return self.broker.inner.rollout(task, bodies, actions, on_short=on_short, seeds=seeds)
        return self.broker.inner.rollout(task, bodies, actions, on_short=on_short, seeds=seeds)

    def close(self) -> None:
        """The member is done: the broker stops waiting for it (the inner evaluator stays open)."""
        if self._open:
            self._open = False
            self.broker._leave()
