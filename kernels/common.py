"""Shared ``@wp.func`` helpers: body indexing constants, support polygons, whole-body quantities."""

from __future__ import annotations

import warp as wp

from ..humanoid import BODY_NAMES, DOF_NAMES

# Body indices within a character and per-character counts, from crowdrise.humanoid's tables.
PELVIS = wp.constant(BODY_NAMES.index("pelvis"))
ABDOMEN = wp.constant(BODY_NAMES.index("abdomen"))
CHEST = wp.constant(BODY_NAMES.index("chest"))
HEAD = wp.constant(BODY_NAMES.index("head"))
UPPER_ARM_L = wp.constant(BODY_NAMES.index("upper_arm_l"))
FOREARM_L = wp.constant(BODY_NAMES.index("forearm_l"))
UPPER_ARM_R = wp.constant(BODY_NAMES.index("upper_arm_r"))
FOREARM_R = wp.constant(BODY_NAMES.index("forearm_r"))
THIGH_L = wp.constant(BODY_NAMES.index("thigh_l"))
SHIN_L = wp.constant(BODY_NAMES.index("shin_l"))
FOOT_L = wp.constant(BODY_NAMES.index("foot_l"))
THIGH_R = wp.constant(BODY_NAMES.index("thigh_r"))
SHIN_R = wp.constant(BODY_NAMES.index("shin_r"))
FOOT_R = wp.constant(BODY_NAMES.index("foot_r"))
BODY_COUNT = wp.constant(len(BODY_NAMES))
DOF_COUNT = wp.constant(len(DOF_NAMES))
COORD_COUNT = wp.constant(7 + len(DOF_NAMES))
"""Joint coordinates per character (free root: 3 position + 4 quaternion, then the DoFs)."""
QD_COUNT = wp.constant(6 + len(DOF_NAMES))
"""Joint velocities per character (free root: 6, then the DoFs)."""

CONTACT_HEIGHT = wp.constant(0.025)
"""A foot corner closer than this to the ground [m] counts as touching it."""
ROCK_HEIGHT = wp.constant(0.06)
"""A sole corner lower than this [m] still bounds the stance for fall detection: a standing foot that rocks onto
its heel lifts its toes ~3 cm, and its contact hull collapsing to the heel line is no fall."""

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
    height: float,
):
    """Appends the sole corners of a foot box lower than ``height`` [m] to ``pts``; returns the new count."""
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
        if p[2] < height:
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


@wp.func
def horizontal(v: wp.vec3):
    """``v`` projected onto the ground plane."""
    return wp.vec3(v[0], v[1], 0.0)


@wp.func
def clamp_length(v: wp.vec3, max_length: float):
    """``v`` shortened to at most ``max_length``."""
    n = wp.length(v)
    if n > max_length:
        return v * (max_length / n)
    return v


@wp.func
def step_toward(x: wp.vec3, goal: wp.vec3, max_step: float):
    """``x`` moved toward ``goal`` by at most ``max_step``."""
    d = goal - x
    n = wp.length(d)
    if n > max_step:
        return x + d * (max_step / n)
    return goal


@wp.func
def pair_split(x: wp.vec3, a: wp.vec3, b: wp.vec3):
    """Where the horizontal projection of ``x`` falls on the segment a→b, 0 at ``a`` and 1 at ``b``."""
    ab = horizontal(b - a)
    n2 = wp.dot(ab, ab)
    if n2 < 1.0e-8:
        return 0.5
    return wp.clamp(wp.dot(horizontal(x - a), ab) / n2, 0.0, 1.0)


@wp.func
def hand_tip(body_q: wp.array[wp.transform], body: int, reach: float):
    """Palm point of a forearm-with-hand capsule [m]."""
    return wp.transform_point(body_q[body], wp.vec3(0.0, 0.0, -reach))


PALM_CONTACT = wp.constant(0.03)
"""A palm point within this of its resting height counts as on the ground [m]."""


@wp.func
def palm_down(tip: wp.vec3, r_hand: float):
    """1 if a palm point (``hand_tip``) touches the ground: within PALM_CONTACT of its resting height ``r_hand``."""
    return int(tip[2] < r_hand + PALM_CONTACT)


@wp.func
def sole_centre(body_q: wp.array[wp.transform], base: int, forward: wp.vec3, ankle_to_sole: float):
    """Midpoint of the two soles [m]: feet origins are the ankles, the sole centre is ahead of them."""
    mid = 0.5 * (
        wp.transform_get_translation(body_q[base + FOOT_L]) + wp.transform_get_translation(body_q[base + FOOT_R])
    )
    return mid + forward * ankle_to_sole
