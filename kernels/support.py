"""Weight support (§6): gravity compensation and a virtual force at the CoM, as joint torques through the
Jacobian transpose of each supporting limb's chain (Coros et al. 2010).

The ground reaction, not an assist force, carries the body: every torque is internal, equal and opposite on
the two bodies of a joint.
"""

from __future__ import annotations

import warp as wp

from .. import humanoid
from ..phases import RisePhase
from ..rise_params import RiseParam as RP
from .common import (
    ABDOMEN,
    BODY_COUNT,
    CHEST,
    COORD_COUNT,
    FOOT_L,
    FOOT_R,
    QD_COUNT,
    SHIN_L,
    SHIN_R,
    THIGH_L,
    THIGH_R,
    clamp_length,
    horizontal,
    pair_split,
)
from .indices import LimbMode
from .limbs import leg_touches
from .measure import Measurement
from .types import CharacterModel, RiseWork, vec31

wp.set_module_options({"enable_backward": False})

vec14 = wp.types.vector(length=len(humanoid.BODY_NAMES), dtype=wp.float32)
vec14i = wp.types.vector(length=len(humanoid.BODY_NAMES), dtype=wp.int32)
mat143 = wp.types.matrix(shape=(len(humanoid.BODY_NAMES), 3), dtype=wp.float32)

# Parent body and first DoF of each body's joint (crowdrise.humanoid: joint b drives body b).
BODY_PARENT = wp.constant(vec14i(*humanoid.BODY_PARENT))
BODY_DOF_START = wp.constant(vec14i(*humanoid.BODY_DOF_START))
BODY_DOF_COUNT = wp.constant(vec14i(*humanoid.BODY_DOF_COUNT))

STANCE_MIN_WIDTH = wp.constant(0.05)
"""Feet closer than this [m] push straight (no sideways turn of their force)."""
STANCE_MIN_HEIGHT = wp.constant(0.2)
"""Floor of the CoM height over an ankle in the legs' lean [m]."""


@wp.func
def limb_of(b: int):
    """Support limb whose chain body ``b`` belongs to: 0/1 arms, 2/3 legs, -1 trunk or head."""
    limb = int(-1)
    if b == 4 or b == 5:
        limb = 0
    elif b == 6 or b == 7:
        limb = 1
    elif b >= 8 and b <= 10:
        limb = 2
    elif b >= 11:
        limb = 3
    return limb


@wp.func
def support_torques(
    c: int,
    body_q: wp.array[wp.transform],
    body_com: wp.array[wp.vec3],
    body_mass: wp.array2d[float],
    joint_X_p: wp.array[wp.transform],
    joint_axis: wp.array[wp.vec3],
    joint_q: wp.array[float],
    gravity: float,
    com: wp.vec3,
    force: wp.vec3,
    weight: wp.vec4,
    knee_support: wp.vec2,
):
    """Gravity compensation and a virtual force at the CoM, as joint torques through the Jacobian transpose.

    Limbs (and the head) carried by the body get τ = Jᵀ(−m g) of the bodies they hold up. ``force`` [N] is a
    virtual force on the CoM, shared among the supporting limbs (``weight``: left/right hand, left/right foot,
    summing to 1); each support's chain from its ground contact to the trunk gets τ = Jᵀ F_i; a foot-bearing
    leg's F_i is turned along the leg's line to the CoM across the stance, so its ankle gets no inversion torque.
    ``knee_support`` marks legs that bear on the knee (the chain is then the hip only). ``gravity`` [m/s²] is its
    magnitude. Returns the DoF torques [N·m], shape (31,).
    """
    base = c * BODY_COUNT
    gvec = wp.vec3(0.0, 0.0, -gravity)
    # subtree mass and first moment of mass, accumulated leaf to root (parents have lower indices)
    sub_m = vec14()
    sub_mc = mat143()
    for b in range(BODY_COUNT):
        m = body_mass[c, b]
        p = wp.transform_point(body_q[base + b], body_com[base + b])
        sub_m[b] = m
        for k in range(3):
            sub_mc[b, k] = m * p[k]
    for i in range(BODY_COUNT - 1):
        b = BODY_COUNT - 1 - i
        par = BODY_PARENT[b]
        sub_m[par] = sub_m[par] + sub_m[b]
        for k in range(3):
            sub_mc[par, k] = sub_mc[par, k] + sub_mc[b, k]
    # A foot on the ground is a strip only a few centimetres wide: it can push the CoM up, but an ankle torque that
    # holds the CoM sideways off it rolls the foot onto its edge (the weight's moment about a foot 0.18 m from the
    # CoM asked the ankle for ~60 N m, and the feet rolled in phase 2). So each foot-bearing leg pushes along its
    # own line to the CoM across the stance; with the weight split by where the CoM lies between the feet, the two
    # legs' sideways pushes cancel.
    a_l = wp.transform_get_translation(body_q[base + FOOT_L])
    a_r = wp.transform_get_translation(body_q[base + FOOT_R])
    across = horizontal(a_r - a_l)
    n_across = wp.length(across)
    tilt_l = wp.vec3(0.0)
    tilt_r = wp.vec3(0.0)
    if n_across > STANCE_MIN_WIDTH:
        u = across / n_across
        tilt_l = u * (wp.dot(com - a_l, u) / wp.max(com[2] - a_l[2], STANCE_MIN_HEIGHT))
        tilt_r = u * (wp.dot(com - a_r, u) / wp.max(com[2] - a_r[2], STANCE_MIN_HEIGHT))
    tau = vec31()
    for b in range(1, BODY_COUNT):
        par = BODY_PARENT[b]
        X_p = body_q[base + par] * joint_X_p[base + b]
        pivot = wp.transform_get_translation(X_p)
        limb = limb_of(b)
        # carried: hold the subtree's weight up relative to the parent (a supporting limb is carried by the
        # ground instead; the spine is carried in proportion to the load the legs take)
        carry = float(1.0)
        if limb >= 0:
            if weight[limb] > 0.0:
                carry = 0.0
        elif b == ABDOMEN or b == CHEST:
            carry = 1.0 - weight[0] - weight[1]
        first = wp.vec3(sub_mc[b, 0], sub_mc[b, 1], sub_mc[b, 2])
        moment = -carry * wp.cross(first - sub_m[b] * pivot, gvec)
        # supporting chains (a limb's own chain, and the spine for the hands) carry their share of the force
        share = float(0.0)
        if limb >= 0:
            share = weight[limb]
            if limb >= 2 and knee_support[limb - 2] > 0.0 and b != THIGH_L and b != THIGH_R:
                share = 0.0  # below a supporting knee nothing transmits the load
        elif b == ABDOMEN or b == CHEST:
            share = weight[0] + weight[1]
        if share > 0.0:
            # the legs carry the body at its CoM; the arms carry the chest (the spine passes the rest on), so
            # their virtual force acts at the chest, not at a CoM near the pelvis (a 0.5 m lever the elbows
            # could not hold)
            x = com
            if limb == 0 or limb == 1 or b == ABDOMEN or b == CHEST:
                x = wp.transform_point(body_q[base + CHEST], body_com[base + CHEST])
            f = share * force
            if limb >= 2 and knee_support[limb - 2] == 0.0:
                if limb == 2:
                    f = f + share * force[2] * tilt_l
                else:
                    f = f + share * force[2] * tilt_r
            moment = moment - wp.cross(x - pivot, f)
        # world axes of the joint's Euler sequence R = R_a0(q0) R_a1(q1) R_a2(q2)
        qd0 = c * QD_COUNT + 6 + BODY_DOF_START[b]
        q0 = c * COORD_COUNT + 7 + BODY_DOF_START[b]
        R = wp.transform_get_rotation(X_p)
        for k in range(BODY_DOF_COUNT[b]):
            a = joint_axis[qd0 + k]
            tau[BODY_DOF_START[b] + k] = wp.dot(wp.quat_rotate(R, a), moment)
            R = R * wp.quat_from_axis_angle(a, joint_q[q0 + k])
    return tau


@wp.func
def support_shares(
    c: int, mdl: CharacterModel, mem: RiseWork, m: Measurement, body_q: wp.array[wp.transform], new_phase: int
):
    """Which limbs bear the weight, and how much of it: (bearing 0/1, weight per hand_l, hand_r, foot_l, foot_r,
    knee support per leg). Hands share the weight by how close the CoM is to them; the legs split theirs by
    where the CoM lies between the feet, on the knees while kneeling; a leg off the ground bears nothing (a
    support torque on a leg in the air spins its light foot: ~500 rad/s in one substep, measured)."""
    base = c * BODY_COUNT
    weight = wp.vec4(0.0)
    knee_support = wp.vec2(0.0)
    bearing = int(0)
    foot_l = wp.transform_get_translation(body_q[base + FOOT_L])
    foot_r = wp.transform_get_translation(body_q[base + FOOT_R])
    feet_share = float(1.0)
    if new_phase == RisePhase.CRAWLING or new_phase == RisePhase.PUSH_UP or new_phase == RisePhase.TUCK:
        bearing = 1
        n_planted = float(0.0)
        hands = wp.vec3(0.0)
        for i in range(2):
            if mem.limb_mode[c, i] == LimbMode.PLANTED:
                n_planted += 1.0
                hands += mem.limb_target[c, i]
        knees = 0.5 * (
            wp.transform_get_translation(body_q[base + SHIN_L]) + wp.transform_get_translation(body_q[base + SHIN_R])
        )
        rear = 0.5 * (foot_l + foot_r)
        if new_phase == RisePhase.PUSH_UP or (
            new_phase == RisePhase.TUCK and mem.tuck_clock[c] < mdl.params[c, RP.TUCK_KNEES_BEAR]
        ):
            # on hands and knees (in the tuck until the feet are on their way down); also while the hands are
            # still swinging into place, or the feet's chains would get the whole weight
            rear = knees
            knee_support = wp.vec2(1.0, 1.0)
        if n_planted > 0.0:
            hands = hands / n_planted
            hand_share = pair_split(m.com, rear, hands)  # grows as the CoM gets closer to the hands
            for i in range(2):
                if mem.limb_mode[c, i] == LimbMode.PLANTED:
                    weight[i] = hand_share / n_planted
            feet_share = 1.0 - hand_share
    elif new_phase == RisePhase.LIFTING or new_phase == RisePhase.RISEN:
        bearing = 1
    if bearing == 1:
        right = pair_split(m.com, foot_l, foot_r)
        ext = mdl.body_half_extent
        off = mdl.body_shape_offset
        touch_l = leg_touches(body_q, base, 0, knee_support[0], off[c, FOOT_L], ext[c, FOOT_L], ext[c, SHIN_L][0])
        touch_r = leg_touches(body_q, base, 1, knee_support[1], off[c, FOOT_R], ext[c, FOOT_R], ext[c, SHIN_R][0])
        if touch_l == 0 and touch_r == 1:
            right = 1.0
        elif touch_l == 1 and touch_r == 0:
            right = 0.0
        elif touch_l == 0 and touch_r == 0:
            feet_share = 0.0
        weight[2] = feet_share * (1.0 - right)
        weight[3] = feet_share * right
    return bearing, weight, knee_support


@wp.func
def support_feedforward(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    joint_q: wp.array[float],
    new_phase: int,
    phase_time: float,
):
    """The support's feed-forward joint torques [N·m] this tick (zero when nothing bears), shape (31,).

    The virtual force is the weight plus CoM damping: without the damping the weight support adds to the legs'
    extension and the body overshoots the top of a rise (a hop). The damping is capped: the push-up starts while
    the roll's landing is still moving (up to 4 m/s), and 12 v of that through the limbs' Jacobians spun a light
    foot to ~1,700 rad/s on a strong character. After standing up (RISEN) the support fades out: held longer, it
    makes the feet creep sideways (measured), and the PD pose and the ankle strategy hold the stance alone.
    """
    p = mdl.params
    ff = vec31()
    bearing, weight, knee_support = support_shares(c, mdl, mem, m, body_q, new_phase)
    if bearing == 1:
        g = mdl.gravity
        damp = clamp_length(p[c, RP.SUPPORT_DAMPING] * m.com_vel, p[c, RP.SUPPORT_DAMP_MAX])
        ff = support_torques(
            c,
            body_q,
            mdl.body_com,
            mdl.body_mass,
            mdl.joint_X_p,
            mdl.joint_axis,
            joint_q,
            g,
            m.com,
            m.mass * (wp.vec3(0.0, 0.0, g) - damp),
            weight,
            knee_support,
        )
        gc_scale = float(1.0)
        if new_phase == RisePhase.RISEN:
            gc_scale = 1.0 - phase_time / p[c, RP.SUPPORT_FADE]
        ff = gc_scale * ff
    return ff
