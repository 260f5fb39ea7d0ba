"""Batched geometry the tasks observe: EvoGym's orientation estimate and shape measures."""

from __future__ import annotations

import numpy as np

PI_EVOGYM = 3.1415926  # EvoGym's C++ writes pi like this in the orientation estimate


def eigen_sum(x: list[float]) -> float:
    """Sum in the order of Eigen's vectorised reduction (SSE2, 2 doubles per packet, two packet
    accumulators, aligned start), so that knife-edge sums round exactly as in EvoGym."""
    n = len(x)
    if n < 2:
        return x[0] if n else 0.0
    end2 = (n // 4) * 4
    end = (n // 2) * 2
    p0 = [x[0], x[1]]
    if end > 2:
        p1 = [x[2], x[3]] if n >= 4 else [0.0, 0.0]
        for i in range(4, end2, 4):
            p0 = [p0[0] + x[i], p0[1] + x[i + 1]]
            p1 = [p1[0] + x[i + 2], p1[1] + x[i + 3]]
        if end2 >= 4:
            p0 = [p0[0] + p1[0], p0[1] + p1[1]]
        if end > end2 and end2 >= 4:
            p0 = [p0[0] + x[end2], p0[1] + x[end2 + 1]]
    res = p0[0] + p0[1]
    for i in range(end, n):
        res += x[i]
    return res


def eigen_rowwise_sum(x: list[float]) -> float:
    """Order of Eigen 3.4's packet-wise partial reduction (rowwise().sum() of a 2 x n matrix):
    x0, then groups of four added as ((a + b) + (c + d)), then the rest one by one."""
    n = len(x)
    if n == 0:
        return 0.0
    size4 = (n - 1) & ~3
    p, i = x[0], 1
    while i < size4:
        p = p + ((x[i] + x[i + 1]) + (x[i + 2] + x[i + 3]))
        i += 4
    while i < n:
        p = p + x[i]
        i += 1
    return p


def orientation_one(pos: np.ndarray, ref: np.ndarray) -> float:
    """EvoGym's object_orientation_at_time (spec §6) for one object's (n, 2) points.

    Follows the C++ arithmetic (Eigen's reduction orders for the centroid and the sums)
    because the estimate is discontinuous where nothing has turned: dots that round above 1
    are clamped to 0.99999, and the wrap to 2pi - theta hangs on the sign of a sum that is
    zero up to rounding. Zero-length offsets stay zero when normalised (Eigen's normalized()),
    so a point on the centroid contributes nothing instead of a NaN.
    """
    n = len(pos)
    cx, cy = (eigen_rowwise_sum(pos[:, k].tolist()) / n for k in (0, 1))
    qx, qy = (eigen_rowwise_sum(ref[:, k].tolist()) / n for k in (0, 1))
    r = pos - (cx, cy)
    q = ref - (qx, qy)
    mag_r = np.sqrt(r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1])
    mag_q = np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        rn = np.where(mag_r[:, None] > 0, r / mag_r[:, None], r)
        qn = np.where(mag_q[:, None] > 0, q / mag_q[:, None], q)
    dot = rn[:, 0] * qn[:, 0] + rn[:, 1] * qn[:, 1]
    dot = np.where(mag_r * mag_q < 0.0000001, 0.99999, dot)
    dot = np.where(dot > 1.0, 0.99999, dot)
    dot = np.where(dot < -1.0, -0.99999, dot)
    angles = np.arccos(dot) * mag_q
    avg = eigen_sum(angles.tolist()) / eigen_sum(mag_q.tolist())
    cross = eigen_sum((rn[:, 0] * qn[:, 1] - rn[:, 1] * qn[:, 0]).tolist())
    return 2 * PI_EVOGYM - avg if cross > 0 else avg


def orientation(pos: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Batched ``orientation_one``: (B, N, 2) positions, references at time 0, (B, N) mask of
    the object's points (a contiguous range per instance) -> (B,) angles in [0, 2pi)."""
    out = np.zeros(len(pos))
    for b in range(len(pos)):
        idx = np.nonzero(mask[b])[0]
        if len(idx):
            out[b] = orientation_one(pos[b, idx], ref[b, idx])
    return out


def hull_area(points: np.ndarray) -> float:
    """Area of the convex hull of (n, 2) points (monotone chain + shoelace).

    EvoGym uses a Jarvis march and the shoelace formula; the hull polygon, hence its area, is
    the same (collinear points change nothing but summation order).
    """
    pts = sorted(map(tuple, points.tolist()))
    if len(pts) < 3:
        return 0.0

    def half(seq):
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    hull = half(pts)[:-1] + half(reversed(pts))[:-1]
    area = 0.0
    for i in range(len(hull)):
        x0, y0 = hull[i]
        x1, y1 = hull[(i + 1) % len(hull)]
        area += x0 * y1 - x1 * y0
    return 0.5 * area


def hull_areas(pos: np.ndarray, n_points: np.ndarray) -> np.ndarray:
    return np.array([hull_area(pos[b, : n_points[b]]) for b in range(len(n_points))])
