"""Shared ``@wp.func`` helpers: body indexing constants, support polygons, whole-body quantities."""

from __future__ import annotations

import warp as wp

# Body indices within a character (crowdrise.humanoid.BODY_NAMES).
PELVIS = wp.constant(0)
ABDOMEN = wp.constant(1)
CHEST = wp.constant(2)
HEAD = wp.constant(3)
UPPER_ARM_L = wp.constant(4)
FOREARM_L = wp.constant(5)
UPPER_ARM_R = wp.constant(6)
FOREARM_R = wp.constant(7)
THIGH_L = wp.constant(8)
SHIN_L = wp.constant(9)
FOOT_L = wp.constant(10)
THIGH_R = wp.constant(11)
SHIN_R = wp.constant(12)
FOOT_R = wp.constant(13)
BODY_COUNT = wp.constant(14)
DOF_COUNT = wp.constant(31)
COORD_COUNT = wp.constant(38)
QD_COUNT = wp.constant(37)

CONTACT_HEIGHT = wp.constant(0.025)
"""A foot corner closer than this to the ground [m] counts as touching it."""

mat82 = wp.types.matrix(shape=(12, 2), dtype=wp.float32)
"""Up to 12 ground contact points (8 sole corners, 2 palms) of one character, in the ground plane."""


@wp.func
def foot_corners(
    body_q: wp.array[wp.transform],
    body: int,
    offset: wp.vec3,
    half: wp.vec3,
    pts: mat82,
    count: int,
):
    """Appends the sole corners of a foot box that touch the ground to ``pts``; returns the new count."""
    X = body_q[body]
    for i in range(4):
        sx = 1.0
        sy = 1.0
        if i % 2 == 1:
            sx = -1.0
        if i >= 2:
            sy = -1.0
        local = offset + wp.vec3(sx * half[0], sy * half[1], -half[2])
        p = wp.transform_point(X, local)
        if p[2] < CONTACT_HEIGHT:
            pts[count, 0] = p[0]
            pts[count, 1] = p[1]
            count += 1
    return pts, count


@wp.func
def hull_distance(pts: mat82, count: int, px: float, py: float):
    """Signed distance [m] of point (px, py) outside the convex hull of ``pts[:count]`` (negative inside).

    O(n^3) over at most 12 points: an edge (i, j) belongs to the hull when every other point lies on one
    side of it. Outside the hull the largest outward edge distance is returned (exact when the closest
    hull feature is an edge interior, a lower bound near a vertex). Returns 1 when ``count`` is 0.
    """
    if count == 0:
        return 1.0
    if count == 1:
        return wp.sqrt((px - pts[0, 0]) ** 2.0 + (py - pts[0, 1]) ** 2.0)
    best = float(-1.0e6)
    found = int(0)
    for i in range(count):
        for j in range(i + 1, count):
            ex = pts[j, 0] - pts[i, 0]
            ey = pts[j, 1] - pts[i, 1]
            length = wp.sqrt(ex * ex + ey * ey)
            if length > 1.0e-4:
                nx = ey / length
                ny = -ex / length
                pos = int(0)
                neg = int(0)
                for k in range(count):
                    s = (pts[k, 0] - pts[i, 0]) * nx + (pts[k, 1] - pts[i, 1]) * ny
                    if s > 1.0e-4:
                        pos += 1
                    if s < -1.0e-4:
                        neg += 1
                if pos == 0 or neg == 0:
                    sign = 1.0
                    if pos > 0:
                        sign = -1.0  # the hull lies on the positive side: outward normal is -n
                    d = sign * ((px - pts[i, 0]) * nx + (py - pts[i, 1]) * ny)
                    if neg == 0 and pos == 0:
                        # all points collinear: distance to the segment
                        t = wp.clamp(((px - pts[i, 0]) * ex + (py - pts[i, 1]) * ey) / (length * length), 0.0, 1.0)
                        d = wp.sqrt((px - pts[i, 0] - t * ex) ** 2.0 + (py - pts[i, 1] - t * ey) ** 2.0)
                    best = wp.max(best, d)
                    found = 1
    if found == 0:
        return wp.sqrt((px - pts[0, 0]) ** 2.0 + (py - pts[0, 1]) ** 2.0)
    return best


@wp.func
def heading_of(q: wp.quat):
    """Unit forward direction of a body on the ground plane: perpendicular to its left (+Y) axis, so a trunk
    pitched past horizontal (folded over, belly facing back) still faces forward; +X projected when +Y is
    vertical (lying on the side)."""
    y = wp.quat_rotate(q, wp.vec3(0.0, 1.0, 0.0))
    h = wp.vec3(y[1], -y[0], 0.0)  # (+Y) x (+Z)
    n = wp.length(h)
    if n < 0.3:
        f = wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))
        h = wp.vec3(f[0], f[1], 0.0)
        n = wp.length(h)
    if n < 1.0e-5:
        return wp.vec3(1.0, 0.0, 0.0)
    return h / n
