"""Demo robots: EvoGym's example bodies (MIT, licence beside them) and a sinusoid gait."""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).parent


def demo_body(name: str = "speed_bot") -> np.ndarray:
    """A body from EvoGym's example world files (single-object worlds, row 0 = top)."""
    from ..sim.world import load_world

    world = load_world(str(HERE / f"{name}.json"))
    obj = world.objects[0]
    full = np.zeros((world.height, world.width), dtype=np.int8)
    h, w = obj.structure.shape
    top = world.height - (obj.y + h)
    full[top: top + h, obj.x: obj.x + w] = obj.structure
    return full


def sine_gait(n_actuators: int, steps: int, period: float = 20.0, amplitude: float = 0.5,
              phase_step: float = 1.0) -> np.ndarray:
    """a[t, j] = clip(1.1 + A sin(2 pi t / period + j * phase_step), 0.6, 1.6)."""
    t = np.arange(steps)[:, None]
    j = np.arange(n_actuators)[None, :]
    return np.clip(1.1 + amplitude * np.sin(2 * np.pi * t / period + j * phase_step), 0.6, 1.6)
