"""RayEvaluator: the Evaluator protocol (aiea_service.evolution.evaluator) on Ray.

- :meth:`RayEvaluator.evaluate` submits every PPO training of the batch (a generation) at once as
  Ray tasks (:mod:`workers.ppo_task`), calls ``progress(result)`` as each one finishes (``ray.wait``),
  so the run loop stores it immediately, and returns the results in request order.
- :meth:`RayEvaluator.rollout` goes through a pool of simulator actors (:mod:`workers.sim_pool`),
  started on first use and kept warm for the rest of the run.
- It connects lazily (first ``evaluate``/``rollout``) following :mod:`workers.cluster`'s policy,
  and :meth:`close` shuts down what it started (the pool; a private local Ray instance).

The driver never runs a simulator or PPO: it only submits, waits and writes the archive.
``stats`` separates the time spent blocked on Ray from the rest, which is the driver's own time.
"""

from __future__ import annotations

import functools
import logging
import math
import threading
import time

from aiea_service.evolution.evaluator import RealRequest, RealResult, RunCancelled

from . import cluster
from .deadline import Deadlines

logger = logging.getLogger(__name__)

class RayEvaluator:
    """Real evaluations as Ray tasks, rollouts through a simulator actor pool.

    :param num_cpus: CPUs per PPO training (Ray resource; torch/Taichi threads follow it).
    :param num_gpus: GPUs per PPO training (the simulator then runs on the GPU).
    :param resources: extra custom Ray resources per training (e.g. ``{"ppo": 1}``).
    :param max_retries: Ray retries of a training after a system failure (worker/node death).
    :param pool_size: simulator actors (default: the cluster's CPUs for PPO, at most 8).
    :param pool_cpus: CPUs each simulator actor holds (fractional).
    :param local_cpus: CPUs of a private local Ray instance (default: this machine's cores).
    :param sim_arch: the pool actors' Taichi arch.
    :param pool: a shared :class:`workers.sim_pool.SimPool` (several runs in one driver share one
        pool; this evaluator then never closes it).

    ``cancel`` (a threading.Event): when set, the trainings still running are cancelled
    (``ray.cancel(force=True)``) and ``evaluate`` raises RunCancelled.
    """

    def __init__(self, *, num_cpus: float = 1, num_gpus: float = 0, resources: dict | None = None,
                 max_retries: int = 3, pool_size: int | None = None, pool_cpus: float = 0.25,
                 local_cpus: int | None = None, sim_arch: str = "cpu", min_chunk: int = 8,
                 pool_scheduling_strategy=None, pool=None):
        if num_cpus <= 0 and not num_gpus and not resources:
            raise ValueError("a PPO training needs some resource (num_cpus > 0)")
        self.num_cpus, self.num_gpus, self.resources = num_cpus, num_gpus, resources
        self.max_retries = int(max_retries)
        self.pool_size, self.pool_cpus, self.sim_arch, self.min_chunk = pool_size, pool_cpus, sim_arch, min_chunk
        self.pool_scheduling_strategy = pool_scheduling_strategy
        self.local_cpus = local_cpus
        self.connection: cluster.RayConnection | None = None
        self.pool = pool
        self._own_pool = pool is None
        self.cancel = threading.Event()
        self.deadlines = Deadlines.from_env()  # per-training deadlines, learnt from this run's measured time per update
        self.stats = {"ray_wait_s": 0.0, "submit_s": 0.0, "trainings": 0, "failed": 0, "system_failures": 0,
                      "rollout_calls": 0, "rollouts": 0, "rollout_s": 0.0}

    # -- connection ---------------------------------------------------------------------------
    def _default_pool_size(self) -> int:
        if self.pool_size:
            return int(self.pool_size)
        cpus = self.local_cpus or _cpu_count()
        return max(1, min(8, int(cpus)))

    def connect(self) -> RayEvaluator:
        if self.connection is None:
            size = self._default_pool_size()
            headroom = math.ceil(size * self.pool_cpus - 1e-9)
            self.connection = cluster.connect(num_cpus=self.local_cpus, headroom=headroom)
            if self.pool_size is None and not self.connection.private:
                import ray

                cpu = ray.cluster_resources().get("CPU", 1)
                self.pool_size = max(1, min(8, int(cpu)))
        return self

    def _ensure_pool(self):
        self.connect()
        if self.pool is None:
            from .sim_pool import SimPool

            self.pool = SimPool(self._default_pool_size(), num_cpus=self._pool_cpus_that_fit(), arch=self.sim_arch,
                                min_chunk=self.min_chunk, scheduling_strategy=self.pool_scheduling_strategy)
        return self.pool

    def _pool_cpus_that_fit(self) -> float:
        return pool_cpus_that_fit(self._default_pool_size(), self.pool_cpus, self.num_cpus)

    def close(self) -> None:
        if self.pool is not None and self._own_pool:
            try:
                self.pool.close()
            finally:
                self.pool = None
        if self.connection is not None:
            self.connection.close()
            self.connection = None

    def __enter__(self) -> RayEvaluator:
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the protocol -------------------------------------------------------------------------
    def evaluate(self, requests: list[RealRequest], progress=None) -> list[RealResult]:
        from .ppo_task import submit

        if not requests:
            return []
        self.connect()
        t0 = time.perf_counter()
        dl = self.deadlines
        dl.slots = _ppo_slots(self.num_cpus)
        for i, r in enumerate(requests):  # deadline.py: an overdue training is cancelled and resubmitted
            dl.add(i, functools.partial(submit, r, num_cpus=self.num_cpus, num_gpus=self.num_gpus,
                                        resources=self.resources, max_retries=self.max_retries),
                   units=_updates(r))
        self.stats["submit_s"] += time.perf_counter() - t0
        out: list[RealResult | None] = [None] * len(requests)
        try:
            while dl.pending:
                if self.cancel.is_set():
                    raise RunCancelled(f"cancelled with {len(dl.pending)} trainings in flight")
                t0 = time.perf_counter()
                results = [(i, self._result(ref, requests[i])) for i, ref in dl.wait(0.5)]
                self.stats["ray_wait_s"] += time.perf_counter() - t0
                for i, res in results:
                    if res.status == "ok":
                        dl.observe(_updates(requests[i]), (res.timings or {}).get("wall_s", 0.0))
                    out[i] = res
                    self.stats["trainings"] += 1
                    self.stats["failed"] += res.status != "ok"
                    if progress is not None:
                        progress(res)
        except BaseException:
            dl.cancel_all()  # cancelled, Ctrl-C, a failing progress callback: stop what still runs
            raise
        finally:
            self.stats["deadline_resubmits"] = dl.resubmits
        return out

    def _result(self, ref, request: RealRequest) -> RealResult:
        """The task's RealResult; a task that could not finish at all becomes a ``failed`` one."""
        import ray
        from ray import exceptions as rex

        try:
            res = ray.get(ref)
        except (rex.LocalRayletDiedError, rex.RaySystemError):
            raise  # this driver lost its cluster: the run fails (and can be resumed), it does not burn budget
        except rex.RayTaskError as exc:  # an error outside the task's own try (e.g. unpickling)
            cause = exc.as_instanceof_cause() if hasattr(exc, "as_instanceof_cause") else exc
            return RealResult(request.eval_id, "failed", error=f"{type(cause).__name__}: {cause}",
                              task_id=_task_id(ref))
        except rex.RayError as exc:  # worker/node death after max_retries, OOM kill, lost object
            self.stats["system_failures"] += 1
            return RealResult(request.eval_id, "failed",
                              error=f"{type(exc).__name__} (after {self.max_retries} retries): {exc}",
                              task_id=_task_id(ref))
        if res.eval_id != request.eval_id:  # cannot happen; guard the archive anyway
            raise RuntimeError(f"training of eval {request.eval_id} returned eval {res.eval_id}")
        return res

    def rollout(self, task: str, bodies: list, actions: list, on_short: str = "stop",
                seeds: list[int | None] | None = None):
        if self.cancel.is_set():
            raise RunCancelled("cancelled before a surrogate rollout")
        pool = self._ensure_pool()
        t0 = time.perf_counter()
        pending = pool.submit(task, bodies, actions, on_short=on_short, seeds=seeds)  # checks input, splits
        t1 = time.perf_counter()
        try:
            return pool.gather(pending)
        finally:
            t2 = time.perf_counter()
            self.stats["submit_s"] += t1 - t0
            self.stats["ray_wait_s"] += t2 - t1
            self.stats["rollout_s"] += t2 - t0
            self.stats["rollout_calls"] += 1
            self.stats["rollouts"] += len(bodies)


def pool_cpus_that_fit(size: int, pool_cpus: float, ppo_cpus: float) -> float:
    """The pool actors' CPUs, or 0 when ``size`` of them would leave a single-node cluster no whole
    PPO slot (the actors live as long as the run: the trainings would wait for ever)."""
    import ray

    nodes = [n for n in ray.nodes() if n.get("Alive")]
    if len(nodes) != 1 or not ppo_cpus:
        return pool_cpus
    cpu = nodes[0].get("Resources", {}).get("CPU", 0.0)
    if cpu - size * pool_cpus >= ppo_cpus or cpu < ppo_cpus:
        return pool_cpus
    logger.warning("a simulator pool of %d x %.2f CPU would leave no %.2g-CPU slot for PPO on this %g-CPU "
                   "node; its actors reserve no CPU instead", size, pool_cpus, ppo_cpus, cpu)
    return 0.0


def _updates(request: RealRequest) -> float:
    return float(getattr(request.settings, "updates", None) or 1)


def _ppo_slots(num_cpus: float) -> int:
    """Trainings the cluster can run at once (alive CPUs / CPUs per training)."""
    import ray

    try:
        return max(1, int(ray.cluster_resources().get("CPU", 1) // max(num_cpus, 1e-9)))
    except Exception:
        return 1


def _cpu_count() -> int:
    import os

    return os.cpu_count() or 1


def _task_id(ref) -> str | None:
    try:
        return ref.task_id().hex()
    except Exception:  # not an ObjectRef of a task
        return None
