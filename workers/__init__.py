"""Ray execution layer for aiea_service (docs/contracts.md: workers/).

- :mod:`workers.cluster`   where the driver connects (private local Ray, or ``RAY_ADDRESS`` / the job's cluster)
- :mod:`workers.ppo_task`  PPO training of one body as a Ray task (retried on worker/node death)
- :mod:`workers.sim_pool`  a pool of simulator actors (warm Taichi runtimes) for batched open-loop rollouts
- :mod:`workers.evaluator` ``RayEvaluator``: the Evaluator protocol over the two
- :mod:`workers.job`       ``python -m workers.job run ...``: the ``ray job submit`` entrypoint

This module imports nothing heavy: ``import workers`` does not import Ray. ``aiea_service`` never
imports this package; only its command line (``aiea_service.cli``, the composition root) does, lazily,
to build the default evaluator. This package never imports the command line (pyproject.toml's
import-linter contracts).
"""

__all__ = ["RayEvaluator"]


def __getattr__(name):  # lazy: importing the package must not import Ray
    if name == "RayEvaluator":
        from .evaluator import RayEvaluator

        return RayEvaluator
    raise AttributeError(name)
