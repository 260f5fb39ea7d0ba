"""RayEvaluator: the Evaluator protocol (aiea_service.evolution.evaluator) on Ray.

- :meth:`RayEvaluator.evaluate` submits every PPO training of the batch (a generation) at once as
  Ray **group tasks** (:mod:`workers.ppo_task`; bodies of one task and settings, see
  :meth:`RayEvaluator.group_size_for`), calls ``progress(result)`` for each body of a group as that
  group finishes (``ray.wait``), so the run loop stores it immediately, and returns the results in
  request order. A group whose worker dies is retried whole by Ray (``max_retries``); its results
  come back once.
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
import os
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
    :param group_size: bodies per group task (default :meth:`group_size_for`: under ``batched`` the
        generation spread evenly over the cluster's PPO slots, under ``sb3`` one body per task).

    ``cancel`` (a threading.Event): when set, the trainings still running are cancelled
    (``ray.cancel(force=True)``) and ``evaluate`` raises RunCancelled.
    """

    def __init__(self, *, num_cpus: float = 1, num_gpus: float = 0, resources: dict | None = None,
                 max_retries: int = 3, pool_size: int | None = None, pool_cpus: float = 0.25,
                 local_cpus: int | None = None, sim_arch: str = "cpu", min_chunk: int = 8,
                 pool_scheduling_strategy=None, pool=None, group_size: int | None = None):
        if num_cpus <= 0 and not num_gpus and not resources:
            raise ValueError("a PPO training needs some resource (num_cpus > 0)")
        if group_size is not None and group_size < 1:
            raise ValueError("group_size must be >= 1")
        self.group_size = group_size
        self.num_cpus, self.num_gpus, self.resources = num_cpus, num_gpus, resources
        self.max_retries = int(max_retries)
        self.pool_size, self.pool_cpus, self.sim_arch, self.min_chunk = pool_size, pool_cpus, sim_arch, min_chunk
        self.pool_scheduling_strategy = pool_scheduling_strategy
        self.local_cpus = local_cpus
        self.connection: cluster.RayConnection | None = None
        self.pool = pool
        self._own_pool = pool is None
        self.cancel = threading.Event()
        self.deadlines = Deadlines.from_env()  # per-group deadlines, learnt from this run's measured time per update
        self._env_deadlines = self.deadlines if "AIEA_DEADLINE_FACTOR" not in os.environ else None
        self.stats = {"ray_wait_s": 0.0, "submit_s": 0.0, "trainings": 0, "failed": 0, "system_failures": 0,
                      "rollout_calls": 0, "rollouts": 0, "rollout_s": 0.0, "groups": 0}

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
            if self.connection.private and self.deadlines is self._env_deadlines:
                # One node, this machine: no link to be cut, so a slow training is only a busy machine
                # (Ray's workers run at nice 15: any foreground job slows them several-fold), and a
                # resubmit would throw its work away. A study shard lost 8 trainings' work so before
                # this. AIEA_DEADLINE_FACTOR set explicitly still applies.
                self.deadlines.factor = 0.0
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
        from aiea_service.evolution.evaluator import group_requests

        from .ppo_task import submit_group

        if not requests:
            return []
        self.connect()
        t0 = time.perf_counter()
        groups = group_requests(requests, self.group_size_for)
        dl = self.deadlines
        dl.slots = self.ppo_slots()
        for i, g in enumerate(groups):  # deadline.py: an overdue group is cancelled and resubmitted
            dl.add(i, functools.partial(submit_group, g, num_cpus=self.num_cpus, num_gpus=self.num_gpus,
                                        resources=self.resources, max_retries=self.max_retries),
                   units=_group_units(g))
        self.stats["submit_s"] += time.perf_counter() - t0
        self.stats["groups"] += len(groups)
        position = {r.eval_id: i for i, r in enumerate(requests)}
        out: list[RealResult | None] = [None] * len(requests)
        try:
            while dl.pending:
                if self.cancel.is_set():
                    raise RunCancelled(f"cancelled with {sum(len(groups[i]) for i in dl.pending)} trainings "
                                       f"in flight")
                t0 = time.perf_counter()
                results = [(i, self._group_results(ref, groups[i])) for i, ref in dl.wait(0.5)]
                self.stats["ray_wait_s"] += time.perf_counter() - t0
                for i, group_results in results:
                    ok = [r for r in group_results if r.status == "ok"]
                    if ok:  # the group's own run time (queueing excluded) teaches the deadline its rate
                        t = ok[0].timings or {}
                        dl.observe(_group_units(groups[i]), t.get("group_wall_s", t.get("wall_s", 0.0)))
                    for res in group_results:  # every body of the group, stored as the group returns
                        out[position[res.eval_id]] = res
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

    def group_size_for(self, requests: list[RealRequest]) -> int:
        """Bodies per group task for these requests (one task, one settings): ``group_size`` if
        set; else under ``sb3`` 1 (each training its own task, in parallel: sb3 gains nothing from groups); under
        ``batched`` ceil(n / slots), slots being the PPO trainings the cluster holds at once
        (:meth:`ppo_slots`): all n in one task on a machine with one slot (2 CPUs and the pool),
        several groups spread over the nodes of a cluster."""
        from aiea_service.evolution.evaluator import default_group_size

        if self.group_size:
            return int(self.group_size)
        return default_group_size(requests, slots=self.ppo_slots())

    def ppo_slots(self) -> int:
        """Group tasks the cluster runs at once: its CPUs (less what this run's simulator pool
        holds) over ``num_cpus``, and likewise for GPUs and custom resources; at least 1."""
        import ray

        total = ray.cluster_resources()
        pool = self.pool
        if pool is not None:
            reserved = len(getattr(pool, "actors", ())) * float(getattr(pool, "num_cpus", 0.0) or 0.0)
        else:
            reserved = self._default_pool_size() * self._pool_cpus_that_fit()
        need = {"CPU": self.num_cpus, "GPU": self.num_gpus, **(self.resources or {})}
        have = {"CPU": total.get("CPU", 0.0) - reserved, **{k: total.get(k, 0.0) for k in need if k != "CPU"}}
        slots = [int(have[k] // v + 1e-9) for k, v in need.items() if v]
        return max(1, min(slots, default=1))

    def _group_results(self, ref, requests: list[RealRequest]) -> list[RealResult]:
        """The group task's RealResults; a task that could not finish at all fails each of its bodies."""
        import ray
        from ray import exceptions as rex

        def failed(error: str) -> list[RealResult]:
            return [RealResult(r.eval_id, "failed", error=error, task_id=_task_id(ref)) for r in requests]

        try:
            res = ray.get(ref)
        except (rex.LocalRayletDiedError, rex.RaySystemError):
            raise  # this driver lost its cluster: the run fails (and can be resumed), it does not burn budget
        except rex.RayTaskError as exc:  # an error outside the task's own try (e.g. unpickling)
            cause = exc.as_instanceof_cause() if hasattr(exc, "as_instanceof_cause") else exc
            return failed(f"{type(cause).__name__}: {cause}")
        except rex.RayError as exc:  # worker/node death after max_retries, OOM kill, lost object
            self.stats["system_failures"] += 1
            return failed(f"{type(exc).__name__} (after {self.max_retries} retries): {exc}")
        if [r.eval_id for r in res] != [r.eval_id for r in requests]:  # cannot happen; guard the archive anyway
            raise RuntimeError(f"training group of evals {[r.eval_id for r in requests]} returned evals "
                               f"{[r.eval_id for r in res]}")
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


GROUP_COST_EXPONENT = 0.6  # a group of G trains in about G**0.6 times one body's time (bench ppo --bodies)


def _group_units(group: list[RealRequest]) -> float:
    """A group task's work for its deadline: PPO updates x G**0.6 (one body: its updates). Batched
    bodies share each step's overheads, so a group's time grows slower than its size (measured
    body-steps per CPU second: G=1 777, G=4 1,730, G=12 2,402), and one rate then fits every size."""
    return _updates(group[0]) * len(group) ** GROUP_COST_EXPONENT


def _cpu_count() -> int:
    import os

    return os.cpu_count() or 1


def _task_id(ref) -> str | None:
    try:
        return ref.task_id().hex()
    except Exception:  # not an ObjectRef of a task
        return None
