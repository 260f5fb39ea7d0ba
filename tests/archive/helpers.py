"""Row builders shared by the archive tests and their crash subprocess (deterministic content)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aiea_service.body import actuator_count, random_body

_rng = np.random.default_rng(0)
BODIES = [random_body(_rng) for _ in range(8)]


def actions_for(body: np.ndarray, seed: int, t: int = 20) -> np.ndarray:
    """A deterministic a*-like matrix in [0.6, 1.6] for ``body``."""
    return np.random.default_rng(seed).uniform(0.6, 1.6, (t, actuator_count(body))).astype(np.float32)


def real_row(i: int, generation: int = 0, t: int = 20, **over) -> dict:
    body = BODIES[i % len(BODIES)]
    row = dict(eval_id=i, candidate_id=i, generation=generation, kind="real", origin="init",
               body=body, body_hash=f"h{i % len(BODIES)}", real_reward=float(i % 7) - 1.5, status="ok",
               actions=actions_for(body, i, t), ppo_timesteps=128 * t, seed=1000 + i, worker="local")
    row.update(over)
    return row


def surrogate_row(i: int, generation: int = 1, matched: int = 0, **over) -> dict:
    body = BODIES[i % len(BODIES)]
    n = actuator_count(body)
    row = dict(candidate_id=i, generation=generation, kind="surrogate",
               origin="mutation", parent_eval_id=matched, body=body, body_hash=f"h{i % len(BODIES)}",
               matched_eval_id=matched, match_distance=3, inherited_columns=list(range(n // 2)),
               filled_columns=list(range(n // 2, n)), surrogate_reward=1.25, error_estimate=0.5, score=1.75,
               selected=False, status="ok")
    row.update(over)
    return row


def batch(b: int, size: int = 5, t: int = 20) -> list[dict]:
    """Write batch ``b`` of a crash test: ``size`` real rows with ids derived from ``b``."""
    return [real_row(b * size + k, generation=b, t=t) for k in range(size)]


def snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``folder`` with size and mtime: equal snapshots = nothing touched."""
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}
