"""Host-side geometric measurements of recorded poses (tests, benchmarks, reports)."""

from __future__ import annotations

import numpy as np

__all__ = ["lowest_point", "quat_matrix"]


def quat_matrix(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion given as (x, y, z, w)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def lowest_point(body_q: np.ndarray, layout) -> float:
    """Lowest point of all of one character's shapes [m]; negative means ground penetration.

    Args:
        body_q: Body poses (px, py, pz, qx, qy, qz, qw), shape (body_count, 7).
        layout: The character's :class:`~crowdrise.humanoid.CharacterLayout`.
    """
    low = np.inf
    for b, shape in enumerate(layout.shapes):
        rot = quat_matrix(body_q[b, 3:])
        c = body_q[b, :3] + rot @ np.asarray(shape.center)
        if shape.kind == "sphere":
            low = min(low, c[2] - shape.size[0])
        elif shape.kind == "capsule":
            low = min(low, c[2] - abs(rot[2, 2]) * shape.size[1] - shape.size[0])
        else:
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * shape.size
            low = min(low, (c + corners @ rot.T)[:, 2].min())
    return float(low)
