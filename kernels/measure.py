"""Measurement of one character per tick: CoM, speeds, tilt, support polygons, pelvis frame, finite flag."""

from __future__ import annotations

import warp as wp

from .common import (
    BODY_COUNT,
    CHEST,
    CONTACT_HEIGHT,
    FOOT_L,
    FOOT_R,
    FOREARM_L,
    FOREARM_R,
    PELVIS,
    ROCK_HEIGHT,
    foot_corners,
    hand_tip,
    hull_distance,
    mat82,
    palm_down,
)
from .indices import Limb
from .types import CharacterModel, Measurement

wp.set_module_options({"enable_backward": False})


@wp.func
def measure_character(
    c: int, mdl: CharacterModel, body_q: wp.array[wp.transform], body_qd: wp.array[wp.spatial_vector]
):
    """Measures character ``c`` from the body states (see :class:`Measurement`)."""
    m = Measurement()
    base = c * BODY_COUNT
    mass = float(0.0)
    com = wp.vec3(0.0)
    com_vel = wp.vec3(0.0)
    max_lin = float(0.0)
    max_ang = float(0.0)
    finite = int(1)
    for b in range(BODY_COUNT):
        X = body_q[base + b]
        v = body_qd[base + b]
        mb = mdl.body_mass[c, b]
        p = wp.transform_point(X, mdl.body_com[base + b])
        lin = wp.vec3(v[0], v[1], v[2])
        ang = wp.vec3(v[3], v[4], v[5])
        if not (wp.isfinite(p) and wp.isfinite(lin) and wp.isfinite(ang)):
            finite = 0
        com += mb * p
        com_vel += mb * lin
        mass += mb
        max_lin = wp.max(max_lin, wp.length(lin))
        max_ang = wp.max(max_ang, wp.length(ang))
    m.mass = mass
    m.com = com / mass
    m.com_vel = com_vel / mass
    m.max_lin = max_lin
    m.max_ang = max_ang
    m.finite = finite

    chest_q = wp.transform_get_rotation(body_q[base + CHEST])
    up = wp.quat_rotate(chest_q, wp.vec3(0.0, 0.0, 1.0))
    m.tilt = wp.acos(wp.clamp(up[2], -1.0, 1.0))

    off_l = mdl.body_shape_offset[c, FOOT_L]
    off_r = mdl.body_shape_offset[c, FOOT_R]
    half_l = mdl.body_half_extent[c, FOOT_L]
    half_r = mdl.body_half_extent[c, FOOT_R]
    stance = mat82()
    n_stance = int(0)
    stance, n_stance = foot_corners(body_q, base + FOOT_L, off_l, half_l, stance, n_stance, ROCK_HEIGHT)
    stance, n_stance = foot_corners(body_q, base + FOOT_R, off_r, half_r, stance, n_stance, ROCK_HEIGHT)
    m.stance_support = hull_distance(stance, n_stance, m.com[0], m.com[1])
    pts = mat82()
    count = int(0)
    pts, count = foot_corners(body_q, base + FOOT_L, off_l, half_l, pts, count, CONTACT_HEIGHT)
    pts, count = foot_corners(body_q, base + FOOT_R, off_r, half_r, pts, count, CONTACT_HEIGHT)
    m.support = hull_distance(pts, count, m.com[0], m.com[1])
    m.foot_points = count

    # palms on the ground extend the support polygon while crawling
    r_hand = mdl.body_half_extent[c, FOREARM_L][0]
    reach = mdl.limb_length[c, Limb.FOREARM] - r_hand
    tip_l = hand_tip(body_q, base + FOREARM_L, reach)
    tip_r = hand_tip(body_q, base + FOREARM_R, reach)
    all_count = count
    if palm_down(tip_l, r_hand) == 1:
        pts[all_count, 0] = tip_l[0]
        pts[all_count, 1] = tip_l[1]
        all_count += 1
    if palm_down(tip_r, r_hand) == 1:
        pts[all_count, 0] = tip_r[0]
        pts[all_count, 1] = tip_r[1]
        all_count += 1
    m.support_all = hull_distance(pts, all_count, m.com[0], m.com[1])
    m.all_points = all_count
    m.tip_l = tip_l
    m.tip_r = tip_r
    m.r_hand = r_hand
    m.reach = reach

    X_pelvis = body_q[base + PELVIS]
    m.pelvis = wp.transform_get_translation(X_pelvis)
    qP = wp.transform_get_rotation(X_pelvis)
    m.pelvis_q = qP
    m.belly = wp.quat_rotate(qP, wp.vec3(1.0, 0.0, 0.0))
    m.side_axis = wp.quat_rotate(qP, wp.vec3(0.0, 1.0, 0.0))
    m.long_axis = wp.quat_rotate(qP, wp.vec3(0.0, 0.0, 1.0))
    m.pelvis_pitch = wp.acos(wp.clamp(m.long_axis[2], -1.0, 1.0))
    m.stand_height = mdl.stand_pelvis_height[c]
    return m


@wp.func
def palm_tip(m: Measurement, i: int):
    """Palm point of hand ``i`` (0 left, 1 right) [m]."""
    if i == 1:
        return m.tip_r
    return m.tip_l
