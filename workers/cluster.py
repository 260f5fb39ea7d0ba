"""The connection policy: which Ray cluster a run uses.

=====================================  ==================================================
situation                              what :func:`connect` does
=====================================  ==================================================
Ray already initialised in this        use it as is (tests' session fixture, a script that
process                                called ``ray.init(address=cluster.address)``)
inside a Ray job (``ray job submit``)  the job's cluster (the job supervisor sets
                                       ``RAY_ADDRESS`` for the entrypoint)
``RAY_ADDRESS=host:6379`` set          that cluster
no ``RAY_ADDRESS``                     a **private** local Ray (``address="local"``), shut
                                       down when the run ends; never attaches silently to
                                       another cluster running on the machine
=====================================  ==================================================

The private local instance declares the machine's cores (or ``num_cpus``) for PPO tasks plus
``headroom`` logical CPUs for the simulator pool, whose actors hold fractional CPUs for life but
only work while PPO does not (within one run the two phases alternate); without the headroom a
pool of 0.25-CPU actors would take a whole PPO slot away on a small machine.

Nothing here imports Ray at module level.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass

LOCAL = "local"
LOOPBACK = "127.0.0.1"
JOB_ENV = "RAY_JOB_CONFIG_JSON_ENV_VAR"  # set by Ray's job supervisor for a job's entrypoint process


def in_ray_job(environ=None) -> bool:
    """True inside the entrypoint process of a Ray job (``ray job submit``)."""
    env = os.environ if environ is None else environ
    return bool(env.get(JOB_ENV))


def job_submission_id(environ=None) -> str | None:
    env = os.environ if environ is None else environ
    try:
        meta = json.loads(env.get(JOB_ENV) or "{}").get("metadata") or {}
    except ValueError:
        return None
    return meta.get("job_submission_id")


def resolve_address(environ=None) -> str:
    """``"local"`` (start a private instance) or the address of the cluster to join."""
    env = os.environ if environ is None else environ
    addr = (env.get("RAY_ADDRESS") or "").strip()
    if addr.startswith(("http://", "https://")):
        raise ValueError(f"RAY_ADDRESS={addr} is a dashboard (job submission) address; a run joins a cluster by "
                         "its GCS address (RAY_ADDRESS=host:6379), or is submitted with `ray job submit`")
    if addr:
        return addr
    if in_ray_job(env):
        return "auto"  # the supervisor always sets RAY_ADDRESS; this is only a fallback
    return LOCAL


@dataclass
class RayConnection:
    address: str  # "local" for a private instance, else what we joined (or "existing")
    started: bool  # this object called ray.init (and close() calls ray.shutdown)
    private: bool  # a private local instance (its resources are exactly what we declared)

    def close(self) -> None:
        if self.started:
            import ray

            if ray.is_initialized():
                ray.shutdown()
            self.started = False


def connect(num_cpus: int | None = None, num_gpus: int | None = None, headroom: int = 1,
            include_dashboard: bool | None = None, runtime_env: dict | None = None,
            log_to_driver: bool | None = None) -> RayConnection:
    """Connect this process to Ray according to the policy above.

    :param num_cpus: private instance only: CPUs for PPO tasks (default: the machine's cores).
    :param num_gpus: private instance only (default: Ray's detection).
    :param headroom: private instance only: extra logical CPUs that host the simulator pool.
    :param runtime_env: when joining a cluster from outside a job (e.g. ``{"py_modules": [...]}``
        if the cluster's image lacks this package); inside a job the job's own env applies.
    """
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if ray.is_initialized():
        return RayConnection("existing", started=False, private=False)
    address = resolve_address()
    if address == LOCAL:
        cpus = int(num_cpus) if num_cpus else (os.cpu_count() or 1)
        for attempt in (1, 2):  # a busy machine can miss Ray's node start-up deadline: try once more
            try:
                # _node_ip_address: the private instance's GCS, raylet and agents listen on loopback only
                ray.init(address=LOCAL, num_cpus=cpus + max(0, int(headroom)), num_gpus=num_gpus,
                         _node_ip_address=LOOPBACK,
                         include_dashboard=bool(include_dashboard), logging_level=logging.WARNING,
                         log_to_driver=bool(log_to_driver), configure_logging=True)
                break
            except Exception as exc:
                if attempt == 2 or "timed out during startup" not in str(exc):
                    raise
                logging.getLogger(__name__).warning("local Ray did not start in time (%s); retrying once", exc)
                ray.shutdown()
        return RayConnection(LOCAL, started=True, private=True)
    ray.init(address=address, runtime_env=runtime_env, logging_level=logging.WARNING,
             log_to_driver=True if log_to_driver is None else log_to_driver)
    return RayConnection(address, started=True, private=False)
