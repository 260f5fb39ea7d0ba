"""Which PPO learner trains a group of bodies: the one dispatch every evaluator goes through.

Engines (``PPOSettings.engine``, ``RunConfig.ppo_engine``, ``aiea run --ppo-engine``):

- ``sb3``: :func:`aiea_service.control.ppo.train_body` for each body in turn (SB3's PPO with the
  fast collection path; every body trains alone). Each body's timings are its own.
- ``batched``: :func:`aiea_service.control.batched.train_bodies`, the group's bodies in one
  batched learner. Its cost is the group's: each body's ``wall_s`` / ``cpu_s`` (and the
  train/eval split) is the group's total divided evenly by the group size, and
  ``timings["group_size"]`` says so.

Either way a body's result is a pure function of (task, body, seed, settings): the batched
learner guarantees it does not depend on the body's companions or slot. That is what keeps a
resumed run exact whatever the grouping was before and after the interruption.

Failures. Under ``sb3`` a body that raises fails alone (it trained alone). Under ``batched`` an exception
stops the whole group and does not say whose body caused it; failing every companion with it
would make a body's result depend on who it trained with (and a resume, which regroups the
bodies still to train, would not be exact). So a group that raises is trained again body by body
(groups of one): each body gets its own result or its own error, and by independence that result
is the one it would have had in the group. The retry costs one more training of the group's
bodies, only when a group fails.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .ppo import PPOSettings, TrainingResult
from .ppo_config import PPO_ENGINES


@dataclass
class TrainingFailure:
    """A body whose training raised: the error text (``Type: message`` + traceback tail)."""

    error: str
    timings: dict[str, float] = field(default_factory=dict)


class _Stopped(BaseException):
    """Carries an exception raised by the caller's ``progress`` out of the failure handling:
    a cancellation is the caller's, never a body's failure."""

    def __init__(self, original: BaseException):
        super().__init__(original)
        self.original = original


def error_text(exc: BaseException) -> str:
    """``Type: message`` plus the last lines of the traceback (the evaluators' error format)."""
    tail = "".join(traceback.format_exc().splitlines(True)[-3:])
    return f"{type(exc).__name__}: {exc}\n{tail}"


def check_engine(engine: str) -> str:
    if engine not in PPO_ENGINES:
        raise ValueError(f"unknown PPO engine {engine!r}; use one of {' | '.join(PPO_ENGINES)}")
    return engine


def train_group(task: str, bodies: list[np.ndarray], seeds: list[int], settings: PPOSettings,
                device: str = "cpu", progress: Callable | None = None) -> list[TrainingResult | TrainingFailure]:
    """Train ``bodies`` (one task, one settings) with ``settings.engine``; one outcome per body, in order.

    A body's training error is its :class:`TrainingFailure`, never an exception of this call; an
    exception raised by ``progress`` (e.g. a cancellation) propagates unchanged.
    """
    if len(bodies) != len(seeds):
        raise ValueError(f"{len(bodies)} bodies but {len(seeds)} seeds")
    if not bodies:
        return []
    engine = check_engine(getattr(settings, "engine", "sb3"))
    guarded = _guard(progress)
    try:
        if engine == "sb3":
            return [_train_alone(task, b, s, settings, guarded) for b, s in zip(bodies, seeds)]
        return _train_batched(task, bodies, seeds, settings, device, guarded)
    except _Stopped as stop:
        raise stop.original from None


def _guard(progress: Callable | None) -> Callable | None:
    if progress is None:
        return None

    def call(*args, **kwargs):
        try:
            return progress(*args, **kwargs)
        except BaseException as exc:
            raise _Stopped(exc) from exc

    return call


def _train_alone(task, body, seed, settings, progress) -> TrainingResult | TrainingFailure:
    from .ppo import train_body

    t0 = time.perf_counter()
    try:
        return train_body(task, body, settings, seed=seed, progress=progress)
    except Exception as exc:  # a failed training is recorded, never scored 0
        return TrainingFailure(error_text(exc), {"wall_s": time.perf_counter() - t0})


def _train_batched(task, bodies, seeds, settings, device, progress) -> list[TrainingResult | TrainingFailure]:
    from .batched import train_bodies

    w0, c0 = time.perf_counter(), time.process_time()
    try:
        results = train_bodies(task, list(bodies), list(seeds), settings, device=device, progress=progress)
    except Exception as exc:
        if len(bodies) == 1:
            return [TrainingFailure(error_text(exc), {"wall_s": time.perf_counter() - w0, "group_size": 1.0})]
        # Whose body failed is unknown: each body alone gets its own outcome (see the module doc).
        return [_train_batched(task, [b], [s], settings, device, progress)[0] for b, s in zip(bodies, seeds)]
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    if len(results) != len(bodies):
        raise RuntimeError(f"the batched learner returned {len(results)} results for {len(bodies)} bodies")
    for res in results:
        res.timings = split_cost(res.timings, wall, cpu, len(bodies))
    return results


def split_cost(timings: dict[str, float], wall: float, cpu: float, size: int) -> dict[str, float]:
    """A group member's timings: the group's measured wall/cpu seconds split evenly over its
    ``size`` bodies; the learner's own train/eval split kept in proportion (``group_size`` and
    the group's totals recorded alongside)."""
    share_wall, share_cpu = wall / size, cpu / size
    out = {"wall_s": share_wall, "cpu_s": share_cpu, "group_size": float(size), "group_wall_s": wall,
           "group_cpu_s": cpu}
    train, evaluate = float(timings.get("train_cpu_s", 0.0)), float(timings.get("eval_cpu_s", 0.0))
    frac = evaluate / (train + evaluate) if train + evaluate > 0 else 0.0
    out["train_cpu_s"], out["eval_cpu_s"] = share_cpu * (1 - frac), share_cpu * frac
    train, evaluate = float(timings.get("train_wall_s", 0.0)), float(timings.get("eval_wall_s", 0.0))
    frac = evaluate / (train + evaluate) if train + evaluate > 0 else 0.0
    out["train_wall_s"], out["eval_wall_s"] = share_wall * (1 - frac), share_wall * frac
    return out
