"""Headless rendering (Pillow, no OpenGL): frame geometry of a rollout, PNG and GIF output."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .body import FIXED, H_ACT, RIGID, SOFT, V_ACT

COLOURS = {
    RIGID: (38, 38, 38),
    SOFT: (175, 175, 175),
    H_ACT: (253, 142, 63),
    V_ACT: (109, 175, 214),
    FIXED: (90, 70, 60),
}
BACKGROUND = (250, 250, 245)


@dataclass
class Polygon:
    corners: np.ndarray  # (4, 2) TL, TR, BR, BL in simulator units
    material: int
    obj: str

    def as_dict(self, decimals: int = 5) -> dict:
        return {"corners": self.corners.round(decimals).tolist(), "material": int(self.material), "object": self.obj}


def frame_polygons(sim, b: int, which: str = "all") -> list[Polygon]:
    """Voxel quads of instance ``b`` of a BatchSimulator at its current snapshot.

    ``which``: "all"; "moving" (the simulated objects: the robot, packages, beams, terrain pieces
    with non-fixed voxels); or "static" (the objects made only of FIXED voxels, which the simulator
    never integrates: their quads are the same in every frame)."""
    if which not in ("all", "moving", "static"):
        raise ValueError(f"which must be 'all', 'moving' or 'static', got {which!r}")
    inst = sim.instances[b]
    pos = sim.snapshot_pos()[b] if which != "static" else None
    polys = []
    for i, obj in enumerate(inst.objects):
        dynamic = i in inst.dynamic
        if (which == "moving" and not dynamic) or (which == "static" and dynamic):
            continue
        if dynamic:
            pts = pos[inst.point_offset[obj.name]: inst.point_offset[obj.name] + obj.n_points]
        else:
            pts = obj.pos
        for v in range(len(obj.voxel_type)):
            polys.append(Polygon(pts[obj.corners[v]].copy(), int(obj.voxel_type[v]), obj.name))
    return polys


def draw(polys: list[Polygon], centre: tuple[float, float], size=(480, 240), span: float = 3.2):
    """Rasterise quads into a Pillow image; ``span`` simulator units across the width."""
    from PIL import Image, ImageDraw

    w, h = size
    scale = w / span
    img = Image.new("RGB", size, BACKGROUND)
    d = ImageDraw.Draw(img)
    cx, cy = centre
    for p in sorted(polys, key=lambda q: q.obj == "robot"):
        xy = [((x - cx) * scale + w / 2, h / 2 - (y - cy) * scale) for x, y in p.corners]
        outline = (30, 30, 30) if p.obj == "robot" else None
        d.polygon(xy, fill=COLOURS.get(p.material, (200, 0, 200)), outline=outline)
    return img


def rollout_geometry(task: str, body: np.ndarray, actions: np.ndarray, every: int = 1,
                     seed: int | None = None, split_static: bool = False) -> list[dict] | dict:
    """Frames of an open-loop rollout as plain data (for a browser animation): one dict per
    kept frame with ``step``, ``robot_com`` and ``polygons`` (corners TL, TR, BR, BL in
    simulator units, material code, object name).

    With ``split_static`` the answer is ``{"world": [polygon, ...], "frames": [...]}``: the
    polygons of the all-FIXED world objects (ground, terrain), which never move, are given once
    in ``world`` and each frame's ``polygons`` holds only the moving objects' (the robot,
    packages, beams, ...); corners are rounded to 4 decimals (5 without ``split_static``)."""
    from .tasks.runner import TaskBatch

    tb = TaskBatch(task, [body], seeds=[seed])
    tb.reset()
    frames = []
    which, decimals = ("moving", 4) if split_static else ("all", 5)

    def keep(step: int) -> None:
        com = tb.coms()["robot"][0]
        frames.append({"step": step, "robot_com": com.round(decimals).tolist() if split_static else com.tolist(),
                       "polygons": [p.as_dict(decimals) for p in frame_polygons(tb.sim, 0, which)]})

    keep(0)
    for t in range(min(len(actions), tb.spec.max_steps)):
        r = tb.step(actions[t: t + 1], need_obs=False)
        if (t + 1) % every == 0 or r.terminated[0] or r.truncated[0]:
            keep(t + 1)
        if r.terminated[0] or r.truncated[0]:
            break
    if split_static:
        return {"world": [p.as_dict(decimals) for p in frame_polygons(tb.sim, 0, "static")], "frames": frames}
    return frames


def render_rollout(task: str, body: np.ndarray, actions: np.ndarray, out: str | Path, every: int = 4,
                   size=(480, 240), seed: int | None = None) -> dict:
    """Replay ``actions`` open loop and write a PNG (last frame) or animated GIF (every k steps)."""
    from .tasks.runner import TaskBatch

    out = Path(out)
    if out.suffix.lower() not in (".png", ".gif"):
        raise ValueError(f"output must end in .png or .gif, got {out.name}")
    tb = TaskBatch(task, [body], seeds=[seed])
    tb.reset()
    gif = out.suffix.lower() == ".gif"

    def snap():
        com = tb.coms()["robot"][0]
        return draw(frame_polygons(tb.sim, 0), (float(com[0]), float(com[1]) + 0.4), size)

    frames = [snap()] if gif else []
    steps = 0
    for t in range(min(len(actions), tb.spec.max_steps)):
        r = tb.step(actions[t: t + 1], need_obs=False)
        steps += 1
        if gif and steps % every == 0:
            frames.append(snap())
        if r.terminated[0] or r.truncated[0]:
            break
    if gif:
        frames[0].save(out, save_all=True, append_images=frames[1:], duration=60, loop=0)
    else:
        frames = [snap()]
        frames[0].save(out)
    return {"out": str(out), "frames": len(frames), "steps": steps}
