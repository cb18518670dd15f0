"""Per-character monitor, phase state machine, rise controller and PD servos: one thread per character.

The kernel reads the physics state, measures the character (CoM, tilt, support polygons, speeds), does all
phase transitions, runs the rise controller of the current phase and applies the joint torques. It never
writes body forces or velocities: characters move only through their joint torques and contacts.

Rise (Kenwright, §4–6): phase 0 (ROLLING) rolls a supine or side-lying body to the front and places the
hands beside the shoulders; phase 1 (CRAWLING) moves the low-dimensional model's point mass (the hip
midpoint) toward the feet support region under the telescopic-limb constraints, swinging the free hand on
a Bézier curve to the side of the body whenever the model can get no closer; phase 2 (LIFTING) releases the
hands and rises vertically keeping the whole-body CoM over the feet. The model's pose maps onto the body by
analytic two-link IK (legs, arms) from the commanded pelvis pose; PD servos track the resulting angles.

PD servo (§6): τ = kp (θ_d − θ) − kd θ'. The spring part is applied here as a joint torque in
``Control.joint_f``, scaled by a per-phase muscle "tone" and clamped to the character's torque limit; the
damping part is the solver's joint damping, integrated implicitly so it is stable at any gain. Joint
torques act equally and oppositely on the two bodies of a joint: they are internal forces.
"""

from __future__ import annotations

import math

import warp as wp

from .common import (
    ABDOMEN,
    BODY_COUNT,
    CHEST,
    CONTACT_HEIGHT,
    COORD_COUNT,
    DOF_COUNT,
    FOOT_L,
    FOOT_R,
    FOREARM_L,
    FOREARM_R,
    PELVIS,
    QD_COUNT,
    SHIN_L,
    THIGH_L,
    THIGH_R,
    foot_corners,
    heading_of,
    hull_distance,
    mat82,
)
from .rise import ankle_angles, bezier, flat_foot, limb_ik, project_shell, smoothstep, trunk_rotation

# RisePhase values (crowdrise.model.RisePhase), mirrored for kernels.
STANDING = wp.constant(1)
FALLING = wp.constant(2)
SETTLING = wp.constant(3)
RESTING = wp.constant(4)
ROLLING = wp.constant(5)
CRAWLING = wp.constant(6)
LIFTING = wp.constant(7)
QUARANTINED = wp.constant(8)

# Metric columns (crowdrise.model.METRIC_NAMES).
M_TIME_FALLEN = wp.constant(0)
M_TIME_RESTED = wp.constant(1)
M_TIME_STOOD = wp.constant(2)
M_ATTEMPTS = wp.constant(3)
M_PEAK_TORQUE = wp.constant(4)
M_BALANCED = wp.constant(5)
M_RISE_TIME = wp.constant(6)
M_SLIP = wp.constant(7)
M_LIMIT_TIME = wp.constant(8)
M_TIME_QUARANTINED = wp.constant(9)
METRIC_COUNT = wp.constant(10)

# Style columns (crowdrise.model.STYLE_NAMES).
S_SPEED = wp.constant(0)
S_COM_HEIGHT = wp.constant(1)
S_LEG_EXT = wp.constant(2)
S_ARM_EXT = wp.constant(3)
S_SWING = wp.constant(4)
S_SWAY = wp.constant(5)
S_LOOK = wp.constant(6)
S_KNEE_SWIVEL = wp.constant(7)
S_ELBOW_SWIVEL = wp.constant(8)
S_TIRED = wp.constant(9)

# Limb columns of the rise memory.
HAND_L = wp.constant(0)
HAND_R = wp.constant(1)
LIMB_FREE = wp.constant(0)
LIMB_SWING = wp.constant(1)
LIMB_PLANTED = wp.constant(2)

# DoF indices (crowdrise.humanoid.DOF_NAMES).
LUMBAR_FLEX = wp.constant(0)
LUMBAR_BEND = wp.constant(1)
LUMBAR_TWIST = wp.constant(2)
THORAX_FLEX = wp.constant(3)
THORAX_TWIST = wp.constant(5)
NECK_FLEX = wp.constant(6)
NECK_TWIST = wp.constant(8)
SHOULDER_L = wp.constant(9)
SHOULDER_R = wp.constant(13)
HIP_L = wp.constant(17)
HIP_R = wp.constant(24)
ANKLE_FLEX_L = wp.constant(21)
ANKLE_INVERT_L = wp.constant(22)
ANKLE_FLEX_R = wp.constant(28)
ANKLE_INVERT_R = wp.constant(29)

# Limb length columns of CrowdModel.character_limb_length.
L_THIGH = wp.constant(0)
L_SHIN = wp.constant(1)
L_UPPER_ARM = wp.constant(2)
L_FOREARM = wp.constant(3)
L_FOOT = wp.constant(4)
L_ANKLE = wp.constant(5)
L_HIP_Y = wp.constant(6)
L_SHOULDER_Y = wp.constant(7)
L_SHOULDER_Z = wp.constant(8)

vec31 = wp.types.vector(length=31, dtype=wp.float32)

JUST_ROSE = wp.constant(9)  # rise_stage value between the end of phase 2 and the end of the support fade
ROLL_TIMEOUT = wp.constant(6.0)
ROLL_PREP = wp.constant(1.0)  # roll from the back: time to plant the leading foot before bridging off it [s]
ROLL_CROSS = wp.constant(0.5)  # sine of the pelvis roll at which the leading arm reaches across the body [1]
ROLL_OVER = wp.constant(0.7)  # ... and at which the leading leg swings across [1]
# Landing (the roll's end). The body falls from its side onto its front at ~5 rad/s; with the push-up's arms
# swinging to their goals (hovering, at the bounded target rate) nothing stopped it, and it rolled on over the
# leading side onto its back (isolated supine bodies, seed 500: 26 of 31 turned on 50-280 deg past face down, and
# the next attempt had to roll again). Braced, 29 of 32 stay on the front. The push-up that follows rarely raises
# the chest from the brace (its timeout, then the tuck fails), so it has HK_ROLL_GIVE_UP: the body rests on its
# front and the next attempt starts prone, from rest (supine bodies standing in 20 s: 20 of 32, against 7).
ROLL_LANDED = wp.constant(3.0)  # the roll's progress (rise_tuck in stage 0) once face down; counts up from here [s]
ROLL_LAND_MIN = wp.constant(0.3)  # landed: brace at least this long [s]
ROLL_LAND_MAX = wp.constant(2.0)  # ... and at most this long before the push-up starts anyway [s]
ROLL_CALM_ANG = wp.constant(1.0)  # ... the push-up starts once every body turns slower than this [rad/s]
# Brace: the leading arm's palm beside the chest (elbow up and back, the push-up's arm: it props the leading side,
# which the roll would go on over), the lower arm stays overhead and a little out, the legs apart.
ROLL_BRACE_LEAD = wp.constant(wp.vec3(-0.9, 0.3, 1.8))  # leading arm: shoulder flexion, abduction, elbow [rad]
ROLL_BRACE_LOW = wp.constant(wp.vec3(2.4, 0.4, 0.0))  # lower arm: shoulder flexion, abduction, elbow [rad]
ROLL_BRACE_HIP_ABDUCT = wp.constant(0.35)  # [rad]
ROLL_BRACE_KNEE = wp.constant(0.2)  # [rad]
# Crowd-aware roll (shared world only): the roll sweeps the pelvis ~0.5 m to the far side and swings the leading
# arm and leg across; in a dense crowd that knocked standing neighbours over (15 of 50 soak falls rooted in a roll).
# Blocked on both sides, the body stays RESTING until a side clears (someone nearby falls or leaves).
ROLL_CLEAR = wp.constant(1.3)  # a standing or lifting pelvis nearer than this on the roll's side blocks it [m]
ROLL_FLIP_MAX = wp.constant(0.5)  # side-axis tilt up to which the lower side may lead instead (near supine) [1]
# The scan reads every character's pelvis (O(N) per resting body, ~0.1 ms of latency per tick on an H100 at
# N = 1,000, which doubled the soak's step time when it ran on every tick); one tick in 30 (every 50 ms at 600 Hz)
# costs a resting body at most that much delay, and on the other ticks no thread of the launch scans.
ROLL_CHECK_TICKS = wp.constant(30)
CRAWL_TIMEOUT = wp.constant(14.0)
CRAWL_ANKLE_MAX = wp.constant(0.436)  # phase 1's ankle dorsiflexion target at most [rad] (25 deg)
LIFT_TIMEOUT = wp.constant(6.0)
STOOD_HOLD = wp.constant(2.0)
RISE_KNOCK_SPEED = wp.constant(2.0)  # CoM speed that ends phase 0 or 1 as a fall [m/s] (rising peaks at ~1.5)
# Phase 0 stage 1 (push-up to hands and knees):
HK_ELBOW_BACK = wp.constant(1.0)  # push-up elbows point up and back
HK_ELBOW_FLARE = wp.constant(0.5)  # ... and out to the side (the shoulder extends only 50 deg)
HK_HAND_OUT = wp.constant(0.25)  # palm goal outside the lying shoulder [m]
HK_HAND_BACK = wp.constant(0.15)  # ... and behind it [m]
HK_HOVER = wp.constant(0.12)  # palm height over the ground while still away from its goal [m]
HK_SWING = wp.constant(1.2)  # shortest hand swing [s] (the targets move at the bounded rate)
HK_PLACED = wp.constant(0.1)  # palm within this of its target before the push [m]
HK_PLACED_DOWN = wp.constant(0.25)  # ... or on the ground within this of it [m]
HK_PLACE_TIMEOUT = wp.constant(2.5)  # ... or this long after the swing began [s]
HK_ARM_EXT0 = wp.constant(0.5)  # the push aims the shoulder this fraction of the arm from the palm (hips straight)
HK_ARM_EXT = wp.constant(0.97)  # ... and this once the knees are under the hips
HK_CHEST_UP = wp.constant(0.88)  # stage 1 ends with the shoulders this fraction of the arm up
HK_CHEST_TIMEOUT = wp.constant(3.5)  # ... or this long after the swing began [s]
# ... or once the shoulders have not risen for this long, at HK_CHEST_STALL_UP of the arm up or more: short bodies'
# pushes stop a few cm short of HK_CHEST_UP and then lay still ~1 s until the timeout (prone, seed 600: 5 of 16)
HK_CHEST_STALL = wp.constant(0.3)  # [s]
HK_CHEST_STALL_UP = wp.constant(0.75)  # [1]
# A push-up after a roll, its chest not up this long after it began, ends the attempt [s]. (3.5 s, then 2.5 s in
# session 14; after the braced landing the push-up rarely raises the chest at all: fallen on four seeds 379/447 at
# 1.5 s against 362/447 at 2.5 s; at 1.0 s seed 0 gave 88 against 95.)
HK_ROLL_GIVE_UP = wp.constant(1.5)
# The tuck's leg schedule runs on a step clock [s]: real time, plus TUCK_HOP_RATE times it while the body is slow
# (so ~9x real time: knee up and foot down take ~0.1 s each, a hop of the feet under the body). The schedule's
# constants come from a cross-entropy search on the CPU (random prone bodies, scored on standing up;
# benchmarks/README).
#
# Step clock at which phase 1 takes over (feet planted where they are) [s]. At 7, a tuck that ended curled up on
# its toes had only ~0.5 s of real time to rock back over its feet (13 of 32 prone bodies then went to phase 1 and
# collapsed); at 20, 5 of 32 did, and 25 of 96 stood against 19 of 96.
TUCK_TIME = wp.constant(20.0)
TUCK_YAW_HOLD = wp.constant(0.5)  # the tuck's arms turn the trunk back toward its start heading by at most [rad]
TUCK_HOP_RATE = wp.constant(7.899)  # extra step-clock rate while the CoM is slower than 0.5 m/s [1]
TUCK_T0 = wp.constant(0.398)  # step clock at which the right leg starts [s]
# ... and the left leg, this much later [s]: (nearly) together the legs hop the feet in (in turn, 2.5 s apart, the
# body fell sideways in half the prone trials while one foot swung: 7 of 32 reached phase 2 together, 3 in turn)
TUCK_GAP = wp.constant(0.04)
TUCK_SWING = wp.constant(0.975)  # knee up, then foot down, each this long [s]
TUCK_KNEES_BEAR = wp.constant(1.6)  # step clock until which the knees carry the legs' share of the weight [s]
TUCK_KNEEL_HIP = wp.constant(1.435)  # kneeling leg: hip flexion [rad]
TUCK_KNEEL_KNEE = wp.constant(1.836)  # ... knee [rad]
TUCK_UP_HIP = wp.constant(2.109)  # knee up and folded: hip [rad]
TUCK_UP_KNEE = wp.constant(2.514)  # ... knee [rad]
# The folded knee comes up under the trunk only so far before the thigh meets the belly: a thick thigh or trunk
# (girth) stops it sooner, and a hip driven on past that pries the trunk up and back off the hands (measured on
# prone bodies of girth 1.2: 6/16 stood at TUCK_UP_HIP, 14/16 at 1.9 rad). The hip's fold is cut by this gain per
# unit of (thigh radius + abdomen half-depth) / thigh length above the nominal body's.
TUCK_UP_HIP_GIRTH = wp.constant(2.8)  # [rad]
TUCK_CLEAR_NOMINAL = wp.constant(0.376)  # (0.037 + 0.055) / 0.245 = 0.3755 of the nominal body, rounded up [1]
TUCK_UP_ABDUCT = wp.constant(0.13)  # ... extra hip abduction (the knee passes outside the trunk) [rad]
TUCK_DOWN_HIP = wp.constant(1.975)  # foot down under the body: hip [rad]
TUCK_DOWN_KNEE = wp.constant(1.958)  # ... knee [rad]
TUCK_DOWN_ANKLE = wp.constant(0.695)  # ... ankle dorsiflexion [rad] (past the 25 deg stop: it is reached early)
TUCK_ARM_EXT = wp.constant(0.944)  # arms straighten to this fraction of their reach as the feet come down [1]
TUCK_LUMBAR = wp.constant(0.63)  # rounded back [rad]
TUCK_THORAX = wp.constant(0.634)
TUCK_NECK = wp.constant(-0.3)
# Phase 2's pelvis rises at this times the rise speed [1] (0.5 until session 16: the legs track 0.8 as well, the
# 0.5 m rise takes ~1.3 s against ~2.2 s, and fallen on four seeds 387/447 stood, median 5.5-5.8 s, against 379/447
# and 6.4 s; with the push-up's stall test, HK_CHEST_STALL)
LIFT_RATE = wp.constant(0.8)
# Phase 2's CoM servo, integral terms:
LIFT_KI = wp.constant(1.5)  # pelvis shift rate per metre of CoM error [1/s]
# ... at most this far [m] (at 6 cm, bodies drifting sideways near the top of the rise held it saturated, the
# pelvis goal ~9 cm off the pelvis, and fell over a foot: prone sets 47/64 and 55/64 stood, at 12 cm 54 and 56)
LIFT_BIAS_MAX = wp.constant(0.12)
LIFT_KI_LEAN = wp.constant(3.0)  # extra trunk lean rate per metre of CoM error behind the soles [rad/(m s)]
LIFT_LEAN_MAX = wp.constant(0.5)  # ... at most this much [rad]
YAW_LEAD = wp.constant(0.15)  # the commanded trunk's yaw leads the pelvis's by at most this [rad]
SUPPORT_DAMP_MAX = wp.constant(9.81)  # cap of the weight support's CoM damping [m/s^2] (1 g)


@wp.func
def _joint_error(target: float, theta: float, lower: float, upper: float):
    """PD position error target − θ [rad] of a joint with range [lower, upper].

    The solver reconstructs a 3-DoF joint's angles from the bodies' relative rotation, wrapped to [−π, π): a
    shoulder pushed past 180° of flexion (its range ends at 160°) reads about −170°. The raw difference would
    then drive the arm the long way round, through the body, at full torque, and fling the body. A reading
    far outside the range is taken the short way round instead; readings in range are used as they are (the
    shoulder's range is wider than π, so a legitimate error can exceed π).
    """
    e = target - theta
    if theta < lower - 0.5 or theta > upper + 0.5:
        if e > wp.pi:
            e -= 2.0 * wp.pi
        elif e < -wp.pi:
            e += 2.0 * wp.pi
    return e


@wp.func
def _apply_pd(
    c: int,
    desired: vec31,
    tone: float,
    feedforward: vec31,
    target_step: float,
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    dof_kp: wp.array2d[float],
    dof_kd: wp.array2d[float],
    dof_torque_limit: wp.array2d[float],
    dof_lower: wp.array2d[float],
    dof_upper: wp.array2d[float],
    joint_f: wp.array[float],
    dof_target: wp.array2d[float],
    dof_torque: wp.array2d[float],
):
    """Applies the saturated PD spring torques of character ``c``.

    Returns the peak active torque ratio |τ_spring| / τ_max (the passive damping is not muscle effort) and
    1 if any joint is past its limit by more than 0.05 rad.
    """
    peak = float(0.0)
    violated = float(0.0)
    for k in range(DOF_COUNT):
        qi = c * COORD_COUNT + 7 + k
        vi = c * QD_COUNT + 6 + k
        theta = joint_q[qi]
        lo = dof_lower[c, k]
        hi = dof_upper[c, k]
        if theta < lo - 0.05 or theta > hi + 0.05:
            violated = 1.0
        # targets move at a bounded rate, so no phase switch snaps a joint (a snapped knee makes the body hop)
        prev = dof_target[c, k]
        d = wp.clamp(prev + wp.clamp(desired[k] - prev, -target_step, target_step), lo, hi)
        limit = dof_torque_limit[c, k]
        spring = wp.clamp(feedforward[k] + tone * dof_kp[c, k] * _joint_error(d, theta, lo, hi), -limit, limit)
        joint_f[vi] = spring
        dof_target[c, k] = d
        dof_torque[c, k] = spring - dof_kd[c, k] * joint_qd[vi]
        peak = wp.max(peak, wp.abs(spring) / wp.max(limit, 1.0e-6))
    return peak, violated


vec14 = wp.types.vector(length=14, dtype=wp.float32)
mat143 = wp.types.matrix(shape=(14, 3), dtype=wp.float32)

# Parent body and first DoF of each body's joint (crowdrise.humanoid: joint b drives body b).
vec14i = wp.types.vector(length=14, dtype=wp.int32)
BODY_PARENT = wp.constant(vec14i(-1, 0, 1, 2, 2, 4, 2, 6, 0, 8, 9, 0, 11, 12))
BODY_DOF_START = wp.constant(vec14i(0, 0, 3, 6, 9, 12, 13, 16, 17, 20, 21, 24, 27, 28))
BODY_DOF_COUNT = wp.constant(vec14i(0, 3, 3, 3, 3, 1, 3, 1, 3, 1, 3, 3, 1, 3))


@wp.func
def _limb_of(b: int):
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
def _support_torques(
    c: int,
    body_q: wp.array[wp.transform],
    body_com: wp.array[wp.vec3],
    body_mass: wp.array2d[float],
    joint_X_p: wp.array[wp.transform],
    joint_axis: wp.array[wp.vec3],
    joint_q: wp.array[float],
    com: wp.vec3,
    force: wp.vec3,
    weight: wp.vec4,
    knee_support: wp.vec2,
):
    """Gravity compensation and a virtual force at the CoM, as joint torques through the Jacobian transpose.

    Limbs (and the head) carried by the body get τ = Jᵀ(−m g) of the bodies they hold up. ``force`` [N] is a
    virtual force on the CoM, shared among the supporting limbs (``weight``: left/right hand, left/right foot,
    summing to 1); each support's chain from its ground contact to the trunk gets τ = Jᵀ F_i, so the ground
    reaction, not an assist force, carries the body (Coros et al. 2010); a foot-bearing leg's F_i is turned along
    the leg's line to the CoM across the stance, so its ankle gets no inversion torque. ``knee_support`` marks
    legs that bear on the knee (the chain is then the hip only). All torques are internal: equal and opposite on
    the two bodies of a joint. Returns the DoF torques [N·m], shape (31,).
    """
    base = c * BODY_COUNT
    gvec = wp.vec3(0.0, 0.0, -9.81)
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
    # holds the CoM sideways off it rolls the foot onto its edge (measured: the weight's moment about a foot
    # 0.18 m from the CoM asked the ankle for ~60 N m, and the feet rolled in phase 2). So each foot-bearing leg
    # pushes along its own line to the CoM across the stance (no inversion torque at the ankle); with the weight
    # split by where the CoM lies between the feet, the two legs' sideways pushes cancel.
    a_l = wp.transform_get_translation(body_q[base + FOOT_L])
    a_r = wp.transform_get_translation(body_q[base + FOOT_R])
    across = _horizontal(a_r - a_l)
    n_across = wp.length(across)
    tilt_l = wp.vec3(0.0)
    tilt_r = wp.vec3(0.0)
    if n_across > 0.05:
        u = across / n_across
        tilt_l = u * (wp.dot(com - a_l, u) / wp.max(com[2] - a_l[2], 0.2))
        tilt_r = u * (wp.dot(com - a_r, u) / wp.max(com[2] - a_r[2], 0.2))
    tau = vec31()
    for b in range(1, BODY_COUNT):
        par = BODY_PARENT[b]
        X_p = body_q[base + par] * joint_X_p[base + b]
        pivot = wp.transform_get_translation(X_p)
        limb = _limb_of(b)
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
def _hand_tip(body_q: wp.array[wp.transform], body: int, reach: float):
    """Palm point of a forearm-with-hand capsule [m]."""
    return wp.transform_point(body_q[body], wp.vec3(0.0, 0.0, -reach))


@wp.func
def _palm_down(tip: wp.vec3, r_hand: float):
    """1 if a palm point (``_hand_tip``) touches the ground: within 3 cm of its resting height ``r_hand`` [m]."""
    return int(tip[2] < r_hand + 0.03)


@wp.func
def _horizontal(v: wp.vec3):
    return wp.vec3(v[0], v[1], 0.0)


@wp.func
def _roll_clearance(body_q: wp.array[wp.transform], phase: wp.array[wp.int32], c: int, P: wp.vec3, away: wp.vec3):
    """Horizontal distance to the nearest standing or lifting pelvis on the ``away`` side of ``P`` [m], capped
    at ROLL_CLEAR: the room a roll toward ``away`` has before its swinging limbs reach someone on their feet."""
    clear = float(ROLL_CLEAR)
    for k in range(phase.shape[0]):
        if k != c and (phase[k] == STANDING or phase[k] == LIFTING):
            rel = _horizontal(wp.transform_get_translation(body_q[k * BODY_COUNT + PELVIS]) - P)
            if wp.dot(rel, away) > 0.0:
                clear = wp.min(clear, wp.length(rel))
    return clear


@wp.func
def _pair_split(x: wp.vec3, a: wp.vec3, b: wp.vec3):
    """Where the horizontal projection of ``x`` falls on the segment a→b, 0 at ``a`` and 1 at ``b``."""
    ab = _horizontal(b - a)
    n2 = wp.dot(ab, ab)
    if n2 < 1.0e-8:
        return 0.5
    return wp.clamp(wp.dot(_horizontal(x - a), ab) / n2, 0.0, 1.0)


@wp.func
def _clamp_length(v: wp.vec3, max_length: float):
    n = wp.length(v)
    if n > max_length:
        return v * (max_length / n)
    return v


@wp.func
def _step_toward(x: wp.vec3, goal: wp.vec3, max_step: float):
    d = goal - x
    n = wp.length(d)
    if n > max_step:
        return x + d * (max_step / n)
    return goal


@wp.func
def _sole_centre(body_q: wp.array[wp.transform], base: int, forward: wp.vec3, ankle_to_sole: float):
    """Midpoint of the two soles [m]: feet origins are the ankles, the sole centre is ahead of them."""
    mid = 0.5 * (
        wp.transform_get_translation(body_q[base + FOOT_L]) + wp.transform_get_translation(body_q[base + FOOT_R])
    )
    return mid + forward * ankle_to_sole


@wp.func
def _swing_clock(
    limb_target: wp.array2d[wp.vec3],
    limb_from: wp.array2d[wp.vec3],
    limb_t: wp.array2d[float],
    c: int,
    i: int,
    speed: float,
    min_duration: float,
    dt: float,
):
    """Advances limb ``i``'s swing parameter (2.5 × the rise speed, at least ``min_duration`` s) to at most 1."""
    dist = wp.length(limb_target[c, i] - limb_from[c, i])
    duration = wp.max(min_duration, dist / wp.max(2.5 * speed, 0.05))
    limb_t[c, i] = wp.min(1.0, limb_t[c, i] + dt / duration)


@wp.func
def _advance_swing(
    limb_target: wp.array2d[wp.vec3],
    limb_from: wp.array2d[wp.vec3],
    limb_t: wp.array2d[float],
    limb_mode: wp.array2d[wp.int32],
    c: int,
    i: int,
    speed: float,
    min_duration: float,
    dt: float,
):
    """Advances limb ``i``'s Bézier swing (``_swing_clock``); plants it at the end. Returns 1 once planted."""
    _swing_clock(limb_target, limb_from, limb_t, c, i, speed, min_duration, dt)
    if limb_t[c, i] >= 1.0:
        limb_mode[c, i] = LIMB_PLANTED
        return 1
    return 0


@wp.func
def _swivel(pole: wp.vec3, axis: wp.vec3, angle: float):
    """Rotates a pole direction about the limb axis (the paper's swivel-plane style parameter)."""
    n = wp.length(axis)
    if n < 1.0e-6 or angle == 0.0:
        return pole
    return wp.quat_rotate(wp.quat_from_axis_angle(axis / n, angle), pole)


@wp.func
def _shoulder_point(body_q: wp.array[wp.transform], joint_X_p: wp.array[wp.transform], base: int, i: int):
    """World position of shoulder ``i`` (0 left, 1 right) [m]: the upper arm's joint anchor on the chest."""
    return wp.transform_point(body_q[base + CHEST], wp.transform_get_translation(joint_X_p[base + 4 + 2 * i]))


@wp.func
def _push_shoulder(palm: wp.vec3, shoulder: wp.vec3, arm_len: float, heading: wp.vec3):
    """Shoulder goal of a planted arm that pushes [m]: ``arm_len`` from the palm along the arm's present
    horizontal slant (a goal straight above a palm behind the shoulder shoves the palm back: it slid 0.4 m,
    measured); the legs bring the body over the hands."""
    across = _horizontal(shoulder - palm)
    back = wp.dot(across, heading)
    if back < 0.0:
        # a palm ahead of its shoulder pushes the body back (measured: it drifted back ~0.5 m/s and the palms
        # ended 0.6 m ahead): that part of the slant is not kept, the shoulder is aimed over the palm
        across = across - back * heading
    across = _clamp_length(across, 0.8 * arm_len)
    return palm + across + wp.vec3(0.0, 0.0, wp.sqrt(arm_len * arm_len - wp.dot(across, across)))


@wp.func
def _arm_ik(
    shoulder: wp.vec3,
    target: wp.vec3,
    chest: wp.quat,
    sgn: float,
    swivel: float,
    upper_arm: float,
    reach: float,
    k0: int,
    desired: vec31,
    elbow_back: float,
):
    """Writes the shoulder and elbow angles that put the palm at ``target`` into ``desired`` (from DoF ``k0``).

    Elbows point toward the feet and a little out (push-up elbows; toward the back they would wing up); the
    style's swivel angle turns them about the shoulder-to-palm axis. ``elbow_back`` tilts them toward the
    back: a prone body's hand beside the chest is only reachable with the elbow up (flat on the floor the
    elbow would have to fold past its limit).
    """
    elbow_dir = (
        -wp.quat_rotate(chest, wp.vec3(0.0, 0.0, 1.0))
        + 0.3 * sgn * wp.quat_rotate(chest, wp.vec3(0.0, 1.0, 0.0))
        + elbow_back
        * (
            HK_ELBOW_FLARE * sgn * wp.quat_rotate(chest, wp.vec3(0.0, 1.0, 0.0))
            - wp.quat_rotate(chest, wp.vec3(1.0, 0.0, 0.0))
        )
    )
    pole = _swivel(elbow_dir, target - shoulder, -sgn * swivel)
    flex, abduct, rot, elbow, _forearm_dir = limb_ik(shoulder, target, upper_arm, reach, chest, pole, sgn, 1.0)
    desired[k0 + 0] = flex
    desired[k0 + 1] = abduct
    desired[k0 + 2] = rot
    desired[k0 + 3] = elbow
    return desired


@wp.func
def _leg_touches(
    body_q: wp.array[wp.transform],
    base: int,
    i: int,
    on_knee: float,
    foot_offset: wp.vec3,
    foot_half: wp.vec3,
    shin_radius: float,
):
    """1 if leg ``i`` (0 left, 1 right) touches the ground where it bears: the knee when kneeling (``on_knee`` > 0),
    else any corner of the foot box."""
    if on_knee > 0.0:
        knee = wp.transform_get_translation(body_q[base + SHIN_L + 3 * i])
        return int(knee[2] < shin_radius + 2.0 * CONTACT_HEIGHT)
    X = body_q[base + FOOT_L + 3 * i]
    low = float(1.0e6)
    for k in range(8):
        sx = 1.0 - 2.0 * float(k % 2)
        sy = 1.0 - 2.0 * float((k // 2) % 2)
        sz = 1.0 - 2.0 * float(k // 4)
        p = wp.transform_point(X, foot_offset + wp.vec3(sx * foot_half[0], sy * foot_half[1], sz * foot_half[2]))
        low = wp.min(low, p[2])
    return int(low < 2.0 * CONTACT_HEIGHT)


@wp.func
def _plant_feet(
    body_q: wp.array[wp.transform],
    base: int,
    c: int,
    limb_target: wp.array2d[wp.vec3],
    limb_mode: wp.array2d[wp.int32],
    foot_heading: wp.array2d[wp.vec3],
):
    """Plants both feet where they are: the ankles become the legs' support anchors, and each foot's toe
    direction is the one its ankle holds it flat along."""
    for i in range(2):
        X = body_q[base + FOOT_L + 3 * i]
        limb_target[c, 2 + i] = wp.transform_get_translation(X)
        limb_mode[c, 2 + i] = LIMB_PLANTED
        foot_heading[c, i] = heading_of(wp.transform_get_rotation(X))


@wp.kernel
def _update_characters(
    # Model:
    body_com: wp.array[wp.vec3],
    joint_X_p: wp.array[wp.transform],
    joint_axis: wp.array[wp.vec3],
    body_mass: wp.array2d[float],
    body_half_extent: wp.array2d[wp.vec3],
    body_shape_offset: wp.array2d[wp.vec3],
    character_stand_pelvis_height: wp.array[float],
    character_limb_length: wp.array2d[float],
    style: wp.array2d[float],
    dof_kp: wp.array2d[float],
    dof_kd: wp.array2d[float],
    dof_torque_limit: wp.array2d[float],
    dof_lower: wp.array2d[float],
    dof_upper: wp.array2d[float],
    fall_tilt: float,
    fall_com_margin: float,
    rest_linear_speed: float,
    rest_angular_speed: float,
    rest_window: float,
    unstable_speed: float,
    falling_tone: float,
    resting_tone: float,
    balance_gain: float,
    balance_damping: float,
    target_rate: float,
    rise_enabled: int,
    com_mapping: int,
    crowd_aware: int,
    dt: float,
    # State in:
    time_in: wp.array[float],
    body_q_in: wp.array[wp.transform],
    body_qd_in: wp.array[wp.spatial_vector],
    joint_q_in: wp.array[float],
    joint_qd_in: wp.array[float],
    phase_in: wp.array[wp.int32],
    phase_time_in: wp.array[float],
    rest_timer_in: wp.array[float],
    metrics_in: wp.array2d[float],
    # Rise memory (in place, one row per thread):
    rise_heading: wp.array[wp.vec3],
    rise_pelvis_cmd: wp.array[wp.vec3],
    rise_pitch_cmd: wp.array[float],
    rise_limb_target: wp.array2d[wp.vec3],
    rise_limb_from: wp.array2d[wp.vec3],
    rise_limb_t: wp.array2d[float],
    rise_limb_mode: wp.array2d[wp.int32],
    rise_stage: wp.array[wp.int32],
    rise_best: wp.array[float],
    rise_stall: wp.array[float],
    rise_stood_timer: wp.array[float],
    rise_roll_top: wp.array[wp.int32],
    rise_push_from_roll: wp.array[wp.int32],
    rise_tuck: wp.array[float],
    rise_lift_start: wp.array[wp.vec3],
    rise_lift_spine: wp.array[wp.vec2],
    rise_lift_bias: wp.array[wp.vec3],
    rise_foot_heading: wp.array2d[wp.vec3],
    rise_slip_anchor: wp.array2d[wp.vec3],
    rise_slip: wp.array2d[float],
    # State out:
    time_out: wp.array[float],
    phase_out: wp.array[wp.int32],
    phase_time_out: wp.array[float],
    rest_timer_out: wp.array[float],
    com_out: wp.array[wp.vec3],
    com_vel_out: wp.array[wp.vec3],
    tilt_out: wp.array[float],
    support_distance_out: wp.array[float],
    metrics_out: wp.array2d[float],
    # Control out:
    joint_f_out: wp.array[float],
    dof_target_out: wp.array2d[float],
    dof_torque_out: wp.array2d[float],
):
    c = wp.tid()
    t = time_in[0]
    if c == 0:
        time_out[0] = t + dt
    base = c * BODY_COUNT

    # ------------------------------------------------------------------ measure
    mass = float(0.0)
    com = wp.vec3(0.0)
    com_vel = wp.vec3(0.0)
    max_lin = float(0.0)
    max_ang = float(0.0)
    finite = int(1)
    for b in range(BODY_COUNT):
        X = body_q_in[base + b]
        v = body_qd_in[base + b]
        m = body_mass[c, b]
        p = wp.transform_point(X, body_com[base + b])
        lin = wp.vec3(v[0], v[1], v[2])
        ang = wp.vec3(v[3], v[4], v[5])
        if not (wp.isfinite(p) and wp.isfinite(lin) and wp.isfinite(ang)):
            finite = 0
        com += m * p
        com_vel += m * lin
        mass += m
        max_lin = wp.max(max_lin, wp.length(lin))
        max_ang = wp.max(max_ang, wp.length(ang))
    com = com / mass
    com_vel = com_vel / mass

    chest_q = wp.transform_get_rotation(body_q_in[base + CHEST])
    up = wp.quat_rotate(chest_q, wp.vec3(0.0, 0.0, 1.0))
    tilt = wp.acos(wp.clamp(up[2], -1.0, 1.0))

    pts = mat82()
    count = int(0)
    pts, count = foot_corners(
        body_q_in, base + FOOT_L, body_shape_offset[c, FOOT_L], body_half_extent[c, FOOT_L], pts, count
    )
    pts, count = foot_corners(
        body_q_in, base + FOOT_R, body_shape_offset[c, FOOT_R], body_half_extent[c, FOOT_R], pts, count
    )
    support = hull_distance(pts, count, com[0], com[1])

    # Palms on the ground extend the support polygon while crawling.
    r_hand = body_half_extent[c, FOREARM_L][0]
    reach = character_limb_length[c, L_FOREARM] - r_hand
    tip_l = _hand_tip(body_q_in, base + FOREARM_L, reach)
    tip_r = _hand_tip(body_q_in, base + FOREARM_R, reach)
    all_count = count
    if _palm_down(tip_l, r_hand) == 1:
        pts[all_count, 0] = tip_l[0]
        pts[all_count, 1] = tip_l[1]
        all_count += 1
    if _palm_down(tip_r, r_hand) == 1:
        pts[all_count, 0] = tip_r[0]
        pts[all_count, 1] = tip_r[1]
        all_count += 1
    support_all = hull_distance(pts, all_count, com[0], com[1])

    X_pelvis = body_q_in[base + PELVIS]
    P = wp.transform_get_translation(X_pelvis)
    qP = wp.transform_get_rotation(X_pelvis)
    belly = wp.quat_rotate(qP, wp.vec3(1.0, 0.0, 0.0))
    side_axis = wp.quat_rotate(qP, wp.vec3(0.0, 1.0, 0.0))
    long_axis = wp.quat_rotate(qP, wp.vec3(0.0, 0.0, 1.0))
    pelvis_pitch = wp.acos(wp.clamp(long_axis[2], -1.0, 1.0))  # long axis from vertical [rad]
    stand_h = character_stand_pelvis_height[c]

    # ------------------------------------------------------------------ generic transitions
    phase = phase_in[c]
    phase_time = phase_time_in[c] + dt
    rest_timer = rest_timer_in[c]
    new_phase = phase
    for j in range(METRIC_COUNT):
        metrics_out[c, j] = metrics_in[c, j]

    if phase != QUARANTINED and (finite == 0 or max_lin > unstable_speed):
        new_phase = QUARANTINED
        metrics_out[c, M_TIME_QUARANTINED] = t
    elif phase == STANDING:
        # a hop (no sole corner on the ground) is not a fall; a tilt or the CoM past the feet is
        if tilt > fall_tilt or (count > 0 and support > fall_com_margin):
            new_phase = FALLING
            if metrics_in[c, M_TIME_FALLEN] < 0.0:
                metrics_out[c, M_TIME_FALLEN] = t
    elif phase == FALLING:
        if phase_time > 0.3 and (max_lin < 1.0 or phase_time > 3.0):
            new_phase = SETTLING
    elif phase == SETTLING or phase == RESTING:
        if max_lin < rest_linear_speed and max_ang < rest_angular_speed:
            rest_timer += dt
        else:
            rest_timer = 0.0
        if phase == SETTLING and rest_timer >= rest_window and not (P[2] > 0.85 * stand_h and tilt < 0.3):
            new_phase = RESTING
            if metrics_in[c, M_TIME_RESTED] < 0.0:
                metrics_out[c, M_TIME_RESTED] = t
        upright = P[2] > 0.85 * stand_h and tilt < 0.3 and support < 0.0
        if upright:
            new_phase = STANDING  # caught itself (or was never down): the standing controller takes over
            rise_stood_timer[c] = 0.0
        elif phase == RESTING:
            if rest_timer == 0.0 and max_lin > 3.0 * rest_linear_speed:
                new_phase = SETTLING
            elif rise_enabled != 0:
                # which side leads the roll: the upper one, so a body on its side rolls straight onto its front
                roll_top = int(side_axis[2] < 0.0)
                go = int(1)
                if crowd_aware != 0 and belly[2] >= -0.6 and int(t / dt + 0.5) % ROLL_CHECK_TICKS != 0:
                    go = 0  # the neighbour scan runs on every ROLL_CHECK_TICKS-th tick only (below)
                elif crowd_aware != 0 and belly[2] >= -0.6:
                    # (Prone bodies do not roll.) The roll led by side s = +-1 (see ROLLING) turns the body
                    # about its long axis, leading side up, and travels toward -s (long axis x up). Check both
                    # directions for people on their feet: prefer a free one, else rest until one clears. It
                    # never rolls toward someone standing (a timed fallback that did knocked them over).
                    across = _horizontal(wp.cross(long_axis, wp.vec3(0.0, 0.0, 1.0)))
                    across = across / wp.max(wp.length(across), 1.0e-6)
                    s_top = 1.0 - 2.0 * float(roll_top)
                    clear_top = _roll_clearance(body_q_in, phase_in, c, P, across * (-s_top))
                    clear_flip = float(0.0)  # a body on its side cannot lead with its lower side
                    if wp.abs(side_axis[2]) < ROLL_FLIP_MAX:
                        clear_flip = _roll_clearance(body_q_in, phase_in, c, P, across * s_top)
                    if clear_top < ROLL_CLEAR and clear_flip >= ROLL_CLEAR:
                        roll_top = 1 - roll_top
                    elif clear_top < ROLL_CLEAR:
                        go = 0  # blocked both ways: rest until a side clears (never roll into someone standing)
                if go == 1:
                    new_phase = ROLLING
                    rise_roll_top[c] = roll_top
                    metrics_out[c, M_ATTEMPTS] = metrics_in[c, M_ATTEMPTS] + 1.0
    if phase == QUARANTINED:
        new_phase = QUARANTINED

    # ------------------------------------------------------------------ rise controller
    desired = vec31()
    tone = float(1.0)
    speed = style[c, S_SPEED] * (1.0 - 0.6 * style[c, S_TIRED])
    thigh = character_limb_length[c, L_THIGH]
    shin = character_limb_length[c, L_SHIN]
    upper_arm = character_limb_length[c, L_UPPER_ARM]
    ankle_h = character_limb_length[c, L_ANKLE]
    hip_y = character_limb_length[c, L_HIP_Y]
    shoulder_y = character_limb_length[c, L_SHOULDER_Y]
    shoulder_dz = character_limb_length[c, L_SHOULDER_Z] - stand_h
    leg = thigh + shin
    h = rise_heading[c]
    use_ik = int(0)
    legs_joint = int(0)
    push_arms = int(0)  # planted arms straighten under the shoulders (a push-up) instead of tracking the model
    # collapsed onto its side (pelvis rolled past ~45° and low): no rise pose has that, so the attempt is over
    # (the height tests alone miss it: a pelvis on its side sits a half-width, ~0.15-0.25 m, above the ground)
    on_side = int(wp.abs(side_axis[2]) > 0.7 and P[2] < 0.4 * stand_h)

    if new_phase == ROLLING:
        if phase != ROLLING:
            rise_stage[c] = 0
            rise_tuck[c] = 0.0  # rise_roll_top was chosen on leaving RESTING
        if rise_stage[c] == 0 and phase == ROLLING and belly[2] < -0.6 and rise_tuck[c] < ROLL_LANDED:
            rise_tuck[c] = ROLL_LANDED  # rolled onto the front: brace and come to rest before the push-up
        landing = int(rise_stage[c] == 0 and rise_tuck[c] >= ROLL_LANDED)
        if landing == 1:
            rise_tuck[c] = rise_tuck[c] + dt
            if belly[2] > -0.2:
                new_phase = SETTLING  # rolled off the front again
            calm = int(max_ang < ROLL_CALM_ANG and belly[2] < -0.8 and rise_tuck[c] > ROLL_LANDED + ROLL_LAND_MIN)
            if calm == 1 or rise_tuck[c] > ROLL_LANDED + ROLL_LAND_MAX:
                landing = 0
        if new_phase == ROLLING and rise_stage[c] == 0 and landing == 0 and belly[2] < -0.6:
            # Prone: fix the rise frame and swing both hands beside the shoulders (paper phase 0).
            rise_push_from_roll[c] = int(phase == ROLLING)  # after the roll's landing, not from rest (HK_ROLL_GIVE_UP)
            rise_stage[c] = 1
            rise_best[c] = 0.0  # stage 1: highest shoulder height so far [m]
            rise_stall[c] = 0.0  # ... and how long since it last rose [s]
            h = wp.normalize(_horizontal(long_axis) + wp.vec3(1.0e-4, 0.0, 0.0))
            rise_heading[c] = h
            rise_pelvis_cmd[c] = P
            rise_pitch_cmd[c] = pelvis_pitch
            lat = wp.cross(wp.vec3(0.0, 0.0, 1.0), h)
            for i in range(2):
                sgn = 1.0 - 2.0 * float(i)
                shoulder = P + wp.quat_rotate(qP, wp.vec3(0.0, sgn * shoulder_y, shoulder_dz))
                # beside the chest, push-up width: the palm can come no closer to a prone body's shoulder (0.12 m
                # above the ground) than ~0.3 m with the elbow within its range
                goal = _horizontal(shoulder) + lat * (sgn * HK_HAND_OUT) - h * HK_HAND_BACK
                tip = tip_l
                if i == 1:
                    tip = tip_r
                rise_limb_from[c, i] = tip
                rise_limb_target[c, i] = goal
                rise_limb_t[c, i] = 0.0
                rise_limb_mode[c, i] = LIMB_SWING
            _plant_feet(body_q_in, base, c, rise_limb_target, rise_limb_mode, rise_foot_heading)
            rise_tuck[c] = 0.0  # stage 1's clock
        if landing == 1:
            # landed on the front: braced against rolling on over (see ROLL_BRACE_LEAD)
            for i in range(2):
                arm = ROLL_BRACE_LOW
                if i == rise_roll_top[c]:
                    arm = ROLL_BRACE_LEAD  # the side that led the roll: rise_roll_top 0 is the left
                desired[SHOULDER_L + 4 * i + 0] = arm[0]
                desired[SHOULDER_L + 4 * i + 1] = arm[1]
                desired[SHOULDER_L + 4 * i + 3] = arm[2]
                desired[HIP_L + 7 * i + 1] = ROLL_BRACE_HIP_ABDUCT
                desired[HIP_L + 7 * i + 3] = ROLL_BRACE_KNEE
        elif rise_stage[c] == 0:
            # Supine or on the side: roll over the front (paper phase 0), led by the upper side's arm and leg.
            s = 1.0
            hip = HIP_L
            sh = SHOULDER_L
            sh_low = SHOULDER_R
            if rise_roll_top[c] == 1:
                s = -1.0
                hip = HIP_R
                sh = SHOULDER_R
                sh_low = SHOULDER_L
            # The leading leg plants its foot and bridges, its hand pressed into the ground, while the spine
            # twists toward the far side: the leading side lifts. Then the leading arm reaches across the body,
            # and once on the side the leading leg swings across too, and the body falls onto its front.
            rolled = side_axis[2] * s  # > 0 once the leading side is up [1]
            if phase_time < ROLL_PREP:
                desired[hip + 0] = 1.0
                desired[hip + 3] = 1.9
                desired[hip + 4] = 0.3
            else:
                if rolled > ROLL_CROSS:
                    rise_tuck[c] = wp.max(rise_tuck[c], 1.0)
                if rolled > ROLL_OVER:
                    rise_tuck[c] = 2.0
                if rise_tuck[c] < 1.5:
                    desired[hip + 0] = -0.2
                    desired[hip + 1] = -0.2
                    desired[hip + 2] = 0.4
                    desired[hip + 3] = 1.8
                    desired[hip + 4] = 0.1
                else:
                    # nearly straight (a bent knee would land in front and prop the body on its side)
                    desired[hip + 0] = 1.0
                    desired[hip + 1] = -0.4
                    desired[hip + 3] = 0.3
                if rise_tuck[c] < 0.5:
                    desired[sh + 0] = -0.7
                    desired[sh + 1] = 0.2
                else:
                    desired[sh + 0] = 1.5
                    desired[sh + 1] = -0.3
            desired[sh_low + 0] = 2.4  # the lower arm overhead, out of the way of the roll
            # the twist decides the direction of the roll (tried: reversed, the body rolls onto the leading side)
            desired[LUMBAR_TWIST] = 0.35 * s
            desired[THORAX_TWIST] = 0.4 * s
            desired[NECK_TWIST] = 0.6 * s
            desired[LUMBAR_FLEX] = 0.3
        elif rise_stage[c] == 2:
            # Tuck (phase 0, end): from hands and knees the legs swing their feet forward under the body (knee up
            # and folded, then the foot down flat with the shin forward; both together, TUCK_GAP), the hands
            # staying planted, the back rounded: a crouch over the feet, from which phase 2 rises. The step clock
            # runs fast while the body is slow, so the feet hop in; it falls back to real time while the body
            # moves. (Before, the body sat back onto its tucked toes and never got its heels down; stepping one
            # knee at a time in real time reached a half kneel, hands down, but the second knee never lifted.)
            tk = rise_tuck[c]
            fast = float(0.0)
            if wp.length(com_vel) < 0.5:
                fast = TUCK_HOP_RATE * speed
            tk = wp.min(TUCK_TIME, tk + (1.0 + fast) * dt)
            rise_tuck[c] = tk
            left_down = float(0.0)
            clear = (body_half_extent[c, THIGH_L][0] + body_half_extent[c, ABDOMEN][0]) / thigh
            up_hip = TUCK_UP_HIP - TUCK_UP_HIP_GIRTH * wp.max(clear - TUCK_CLEAR_NOMINAL, 0.0)
            for i in range(2):
                k0 = HIP_L + 7 * i
                t_leg = tk - TUCK_T0 - float(1 - i) * TUCK_GAP  # the right leg (i = 1) first
                l_up = smoothstep(t_leg / TUCK_SWING)  # knee up and folded under
                l_down = smoothstep((t_leg - TUCK_SWING) / TUCK_SWING)  # foot forward and down, flat
                desired[k0 + 0] = TUCK_KNEEL_HIP + (up_hip - TUCK_KNEEL_HIP) * l_up + (TUCK_DOWN_HIP - up_hip) * l_down
                desired[k0 + 1] = 0.12 + TUCK_UP_ABDUCT * l_up - 0.05 * l_down
                desired[k0 + 3] = (
                    TUCK_KNEEL_KNEE + (TUCK_UP_KNEE - TUCK_KNEEL_KNEE) * l_up + (TUCK_DOWN_KNEE - TUCK_UP_KNEE) * l_down
                )
                desired[k0 + 4] = 0.4 - 0.1 * l_up + (TUCK_DOWN_ANKLE - 0.3) * l_down
                if i == 0:
                    left_down = l_down
            desired[LUMBAR_FLEX] = TUCK_LUMBAR
            desired[THORAX_FLEX] = TUCK_THORAX
            if left_down > 0.5 and support < -0.03 and wp.length(com_vel) < 0.4:
                # balanced over the feet alone: phase 2 (the hands are released)
                new_phase = LIFTING
                rise_heading[c] = heading_of(qP)
                for i in range(2):
                    rise_limb_mode[c, i] = LIMB_FREE
            desired[NECK_FLEX] = TUCK_NECK
            # the arms keep the hands where they are planted (IK from the chest as it is); as the feet come down
            # they straighten along their present line, which pushes the body back over the feet (without it,
            # measured: half the hops ended curled up with the pelvis level and the feet on their toe tips behind)
            q_chest = wp.transform_get_rotation(body_q_in[base + CHEST])
            # the IK's chest is the chest turned back to its heading when the tuck began (rise_lift_start holds it
            # in the tuck): from the chest as it is, the arms follow any yaw of the trunk about the planted hands
            # (measured: one shoulder flexed to 2.8 rad while the other went to 0.5 over 1.5 s, and the body tipped
            # onto its side). Prone sets: 58/64 and 59/64 stand (54, 56); turned back to the rise heading, 48 and 46.
            hc = heading_of(q_chest)
            h_ref = rise_lift_start[c]
            yaw = wp.clamp(wp.atan2(wp.cross(hc, h_ref)[2], wp.dot(hc, h_ref)), -TUCK_YAW_HOLD, TUCK_YAW_HOLD)
            q_chest = wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw) * q_chest
            for i in range(2):
                sgn = 1.0 - 2.0 * float(i)
                target = rise_limb_target[c, i] + wp.vec3(0.0, 0.0, r_hand)
                shoulder = _shoulder_point(body_q_in, joint_X_p, base, i)
                line = shoulder - target
                arm_now = wp.length(line)
                if arm_now > 1.0e-3:
                    arm_goal = arm_now + (TUCK_ARM_EXT * (upper_arm + reach) - arm_now) * left_down
                    shoulder = target + line * (wp.max(arm_goal, arm_now) / arm_now)
                desired = _arm_ik(
                    shoulder,
                    target,
                    q_chest,
                    sgn,
                    style[c, S_ELBOW_SWIVEL],
                    upper_arm,
                    reach,
                    SHOULDER_L + 4 * i,
                    desired,
                    0.0,
                )
            if new_phase == LIFTING:
                rise_stage[c] = 0
            elif tk >= TUCK_TIME:
                new_phase = CRAWLING
                rise_best[c] = 1.0e6
                rise_stall[c] = 0.0
                rise_stage[c] = 0
                rise_pelvis_cmd[c] = P
                rise_pitch_cmd[c] = pelvis_pitch
                _plant_feet(body_q_in, base, c, rise_limb_target, rise_limb_mode, rise_foot_heading)
            elif phase_time > ROLL_TIMEOUT + 6.0 or P[2] < ankle_h + 0.04 or on_side == 1:
                new_phase = SETTLING
        else:
            use_ik = 1
            rise_tuck[c] = rise_tuck[c] + dt  # stage 1's clock
            # the swing's targets move at the bounded target rate, so the palm lags them: a hand is planted
            # (and the push starts) only once its palm is where it was sent (or the wait times out)
            done = int(1)
            sh_z = 0.5 * (
                _shoulder_point(body_q_in, joint_X_p, base, 0)[2] + _shoulder_point(body_q_in, joint_X_p, base, 1)[2]
            )
            for i in range(2):
                if rise_limb_mode[c, i] == LIMB_SWING:
                    tip = tip_l
                    if i == 1:
                        tip = tip_r
                    late = int(rise_tuck[c] > HK_PLACE_TIMEOUT)
                    _swing_clock(rise_limb_target, rise_limb_from, rise_limb_t, c, i, speed, HK_SWING, dt)
                    off = wp.length(_horizontal(tip - rise_limb_target[c, i]))
                    near = int(off < HK_PLACED or (_palm_down(tip, r_hand) == 1 and off < HK_PLACED_DOWN))
                    if rise_limb_t[c, i] >= 1.0 and (near == 1 or late == 1):
                        rise_limb_mode[c, i] = LIMB_PLANTED
                    else:
                        done = 0
            # start pose: knees drawn under the hips (hands-and-knees), trunk level, toes tucked; the hips
            # rise as the thighs swing under the body
            legs_joint = 1
            if done == 0:
                legs_joint = 2  # legs stay out behind while the hands are placed
            push_arms = 1
            z_table = 0.9 * thigh + 0.03
            goal = wp.vec3(P[0], P[1], z_table)
            rise_pelvis_cmd[c] = _step_toward(rise_pelvis_cmd[c], goal, 0.5 * speed * dt)
            lead = rise_pelvis_cmd[c] - P
            if wp.length(lead) > 0.08:
                rise_pelvis_cmd[c] = P + lead * (0.08 / wp.length(lead))
            rise_pitch_cmd[c] = rise_pitch_cmd[c] + wp.clamp(1.5708 - rise_pitch_cmd[c], -0.5 * dt, 0.5 * dt)
            # on hands and knees once the arms have pushed the chest up, not only the hips (the hips rise
            # faster than the rate-limited arms straighten: measured, the tuck then started chest down)
            chest_raised = int(sh_z > HK_CHEST_UP * (upper_arm + reach))
            if done == 1:
                if sh_z > rise_best[c] + 0.01:
                    rise_best[c] = sh_z
                    rise_stall[c] = 0.0
                else:
                    rise_stall[c] = rise_stall[c] + dt
            # the push can get the shoulders no higher (short arms stop a few cm short of HK_CHEST_UP): tuck from here
            stalled = int(rise_stall[c] > HK_CHEST_STALL and sh_z > HK_CHEST_STALL_UP * (upper_arm + reach))
            chest_up = int(chest_raised == 1 or stalled == 1 or rise_tuck[c] > HK_CHEST_TIMEOUT)
            if chest_raised == 0 and rise_tuck[c] > HK_ROLL_GIVE_UP and rise_push_from_roll[c] == 1:
                # a push-up after a roll that has not raised the chest: rest on the front and start again from
                # there (tucked from it, the body fell onto its side: CPU soak crowd, 1 of 62 such tucks rose,
                # and the next attempt had to roll again; prone attempts' tucks rose 60 of 98)
                new_phase = SETTLING
                chest_up = 0
            if done == 1 and P[2] > 0.8 * z_table and chest_up == 1 and rise_tuck[c] > 0.6:
                rise_stage[c] = 2  # on hands and knees: tuck the feet under
                rise_tuck[c] = 0.0
                rise_lift_start[c] = heading_of(wp.transform_get_rotation(body_q_in[base + CHEST]))
                # the hands hold where the palms are (the push brings the shoulders over them and the palms
                # slip: kept, the stage-2 goals were ~0.5 m ahead and the arms reached for them, head first)
                rise_limb_target[c, 0] = _horizontal(tip_l)
                rise_limb_target[c, 1] = _horizontal(tip_r)
        # the roll and the push-up each have ROLL_TIMEOUT (the push-up on its own clock: it may follow a roll)
        if new_phase == ROLLING and (
            (rise_stage[c] == 0 and phase_time > ROLL_TIMEOUT) or (rise_stage[c] == 1 and rise_tuck[c] > ROLL_TIMEOUT)
        ):
            new_phase = SETTLING

    elif new_phase == CRAWLING:
        use_ik = 1
        if wp.length(h) < 0.5:
            # spawned into phase 1: hands and feet are planted where they are
            h = heading_of(qP)
            rise_heading[c] = h
            rise_pelvis_cmd[c] = P
            rise_pitch_cmd[c] = pelvis_pitch
            rise_best[c] = 1.0e6
            rise_stall[c] = 0.0
            rise_limb_target[c, 0] = _horizontal(tip_l)
            rise_limb_target[c, 1] = _horizontal(tip_r)
            rise_limb_mode[c, 0] = LIMB_PLANTED
            rise_limb_mode[c, 1] = LIMB_PLANTED
            _plant_feet(body_q_in, base, c, rise_limb_target, rise_limb_mode, rise_foot_heading)
        feet = 0.5 * (rise_limb_target[c, 2] + rise_limb_target[c, 3]) + h * (0.25 * character_limb_length[c, L_FOOT])
        # -- low-dimensional model (eq. 1, phase 1): limbs within [min, max] (primary), point mass over the
        #    feet support region (secondary). Fixed iterations; primary constraints projected last.
        arm_max = (shoulder_dz + (upper_arm + reach) * 0.92) * style[c, S_ARM_EXT]
        arm_min = 0.35 * arm_max
        leg_max = (leg * 0.97) * style[c, S_LEG_EXT]
        leg_min = 0.3 * leg
        # sit back over the feet (heels) rather than piking: the legs are strong, the arms are not
        z_pref = ankle_h + 0.42 * leg * style[c, S_COM_HEIGHT]
        # the point mass is the CoM: the pelvis goal carries the CoM over the feet (its offset from the pelvis
        # kept), the model's limb constraints are on the pelvis
        to_feet = _horizontal(feet - com)
        goal = wp.vec3(P[0] + to_feet[0], P[1] + to_feet[1], z_pref)
        cm = rise_pelvis_cmd[c]
        # keep the point mass on the line between the hands and the feet (no sideways drift)
        lat_axis = wp.cross(wp.vec3(0.0, 0.0, 1.0), h)
        mid = 0.5 * (feet + 0.5 * (rise_limb_target[c, 0] + rise_limb_target[c, 1]))
        goal = goal + lat_axis * (wp.dot(mid - goal, lat_axis))
        for _it in range(10):
            cm = cm + 0.35 * (goal - cm)
            for i in range(2):
                if rise_limb_mode[c, i] == LIMB_PLANTED:
                    cm = project_shell(cm, rise_limb_target[c, i], arm_min, arm_max)
            for i in range(2):
                cm = project_shell(cm, rise_limb_target[c, 2 + i], leg_min, leg_max)
            cm = wp.vec3(cm[0], cm[1], wp.max(cm[2], ankle_h + 0.12))
        cmd = _step_toward(rise_pelvis_cmd[c], cm, speed * dt)
        lead = cmd - P
        if wp.length(lead) > 0.07:
            cmd = P + lead * (0.07 / wp.length(lead))
        rise_pelvis_cmd[c] = cmd
        # trunk pitched so the shoulders sit above the hands
        hands = 0.5 * (rise_limb_target[c, 0] + rise_limb_target[c, 1])
        shoulder_goal = hands + wp.vec3(0.0, 0.0, 0.8 * (upper_arm + reach))
        to_shoulder = shoulder_goal - cmd
        pitch_goal = wp.clamp(wp.atan2(wp.dot(to_shoulder, h), to_shoulder[2]), 0.2, 2.0)
        rise_pitch_cmd[c] = rise_pitch_cmd[c] + wp.clamp(pitch_goal - rise_pitch_cmd[c], -0.4 * dt, 0.4 * dt)
        # a rounded back brings the shoulders down toward the hands
        desired[LUMBAR_FLEX] = 0.35
        desired[THORAX_FLEX] = 0.3
        # -- progress and support-hand swaps
        d_c = wp.max(support, 0.0) + 0.25 * wp.length(to_feet)  # CoM distance to the feet support region
        if d_c < rise_best[c] - 0.01:
            rise_best[c] = d_c
            rise_stall[c] = 0.0
        else:
            rise_stall[c] = rise_stall[c] + dt
        swinging = int(-1)
        for i in range(2):
            if rise_limb_mode[c, i] == LIMB_SWING:
                swinging = i
        if swinging < 0 and rise_stall[c] > 0.35 and wp.length(cm - cmd) < 0.03 and d_c > 0.08:
            # "when it can get no closer": swing the hand farther from the feet to the side of the body at
            # the point mass; the other hand is the support meanwhile.
            far = int(0)
            if wp.dot(rise_limb_target[c, 1] - feet, h) > wp.dot(rise_limb_target[c, 0] - feet, h):
                far = 1
            sgn = 1.0 - 2.0 * float(far)
            lat = wp.cross(wp.vec3(0.0, 0.0, 1.0), h)
            ahead = wp.max(0.12, 0.5 * wp.dot(rise_limb_target[c, far] - cmd, h))
            goal_hand = _horizontal(cmd) + h * ahead + lat * (sgn * (shoulder_y + 0.06))
            tip = tip_l
            if far == 1:
                tip = tip_r
            rise_limb_from[c, far] = tip
            rise_limb_target[c, far] = goal_hand
            rise_limb_t[c, far] = 0.0
            rise_limb_mode[c, far] = LIMB_SWING
            rise_stall[c] = 0.0
            rise_best[c] = 1.0e6
        if swinging >= 0:
            _advance_swing(rise_limb_target, rise_limb_from, rise_limb_t, rise_limb_mode, c, swinging, speed, 0.35, dt)
        # -- CoM over the feet support region: phase 2 (4 cm inside while a palm is down and may carry weight; with
        #    both palms off the ground, anywhere inside: nothing else holds the body, and phase 1's low pelvis goal
        #    folded a body spawned reaching for the ground, its CoM just inside its toes, over onto its back)
        palms_down = int(all_count > count)
        if (support < -0.04 or (palms_down == 0 and support < 0.0)) and wp.length(com_vel) < 0.3:
            new_phase = LIFTING
            rise_limb_mode[c, 0] = LIMB_FREE
            rise_limb_mode[c, 1] = LIMB_FREE
        elif (
            phase_time > CRAWL_TIMEOUT or (P[2] < ankle_h + 0.06 and phase_time > 2.0) or belly[2] > 0.2 or on_side == 1
        ):
            # no progress, collapsed, or rolled off the front: fall back and try again
            new_phase = SETTLING

    elif new_phase == LIFTING:
        use_ik = 1
        if wp.length(h) < 0.5 or phase != LIFTING or phase_time_in[c] == 0.0:
            # entering phase 2 (or spawned into it, e.g. crouched): the model starts where the body is
            if wp.length(h) < 0.5:
                h = heading_of(qP)
                rise_heading[c] = h
            rise_pelvis_cmd[c] = P
            rise_pitch_cmd[c] = pelvis_pitch
            rise_lift_start[c] = wp.vec3(rise_pitch_cmd[c], P[2], 0.0)  # trunk pitch [rad], pelvis height [m]
            q_spine = c * COORD_COUNT + 7
            rise_lift_spine[c] = wp.vec2(joint_q_in[q_spine + LUMBAR_FLEX], joint_q_in[q_spine + THORAX_FLEX])
            rise_lift_bias[c] = wp.vec3(P[0], P[1], 0.0)
            rise_limb_mode[c, 0] = LIMB_FREE
            rise_limb_mode[c, 1] = LIMB_FREE
            _plant_feet(body_q_in, base, c, rise_limb_target, rise_limb_mode, rise_foot_heading)
        # Phase 2 (eq. 1): the point mass rises vertically toward full leg extension (secondary) while its
        # horizontal position is servoed so the CoM stays over the feet support region (primary). The legs
        # follow by IK from the commanded pelvis; the trunk straightens as the hips rise.
        feet = _sole_centre(body_q_in, base, h, body_shape_offset[c, FOOT_L][0])
        com_ref = com
        if com_mapping == 0:
            com_ref = P  # fast mapping: the hip midpoint stands in for the CoM
        err = _horizontal(com_ref - feet)
        err_fwd = wp.dot(err, h)
        cmd = rise_pelvis_cmd[c]
        # integral terms: the PD-tracked legs sag, so a lead proportional to the error alone leaves a steady CoM
        # error (measured: 6-10 cm behind the soles, and a sideways drift to 17 cm that nothing corrected)
        # (the pelvis goal is anchored in the world, not on the pelvis: a goal that rides along with the pelvis
        # follows it when it drifts, measured: 0.2-0.4 m sideways off the feet, hips and ankles at their limits)
        bias = rise_lift_bias[c]
        anchor = wp.vec3(bias[0], bias[1], 0.0) - LIFT_KI * dt * err
        anchor = _horizontal(P) + _clamp_length(anchor - _horizontal(P), LIFT_BIAS_MAX)
        bias_lean = wp.clamp(bias[2] - LIFT_KI_LEAN * dt * err_fwd, -0.2, LIFT_LEAN_MAX)
        rise_lift_bias[c] = wp.vec3(anchor[0], anchor[1], bias_lean)
        # primary: shift the pelvis against the CoM error (the pelvis carries most of the mass)
        shift = -0.8 * err - 0.2 * _horizontal(com_vel)
        shift = _clamp_length(shift, 0.04)  # the legs can move the pelvis only so far; lean does the rest
        target_xy = anchor + shift
        z0 = rise_lift_start[c][1]
        z_top = stand_h  # the legs end straight, as the standing pose has them (no snap when it takes over)
        z = cmd[2]
        # a CoM behind the soles but inside the feet may rise too: in a deep squat the ankles are at their stop,
        # so the pelvis can only come forward by rising (the knee stays put, the thigh swings up)
        behind = int(err_fwd < 0.0 and wp.abs(wp.dot(err, wp.cross(wp.vec3(0.0, 0.0, 1.0), h))) < 0.05)
        if support < -0.01 and (wp.length(err) < 0.09 or (behind == 1 and support < -0.025)):
            # ease into the top so the body arrives at rest over the feet
            z = wp.min(z_top, z + LIFT_RATE * speed * wp.clamp((z_top - z) / 0.15, 0.2, 1.0) * dt)
        z = wp.min(z, P[2] + 0.06)  # do not run away from the body
        cmd = wp.vec3(target_xy[0], target_xy[1], z)
        rise_pelvis_cmd[c] = cmd
        s_up = wp.clamp((z - z0) / wp.max(z_top - z0, 0.05), 0.0, 1.0)
        # trunk: from its start lean to upright; leaning further forward brings a CoM that is behind forward
        lean = rise_lift_start[c][0] * (1.0 - smoothstep(s_up)) + wp.clamp(-2.0 * err_fwd, -0.2, 0.3)
        lean = lean + bias_lean * (1.0 - smoothstep(s_up))  # straight legs stand upright over the feet
        rise_pitch_cmd[c] = wp.clamp(lean, -0.1, 1.4)
        # a back rounded at the start (phase 1 reaches down to the hands) unrounds as the body rises
        unround = 1.0 - smoothstep(s_up)
        desired[LUMBAR_FLEX] = rise_lift_spine[c][0] * unround
        desired[THORAX_FLEX] = rise_lift_spine[c][1] * unround
        for i in range(2):
            k0 = SHOULDER_L + 4 * i
            desired[k0 + 0] = 1.5 * (1.0 - s_up)  # arms forward as a counterweight, at the sides at the end
            desired[k0 + 3] = 0.2
        if s_up >= 0.85 and P[2] > 0.85 * stand_h and tilt < 0.3 and support < -0.02:
            new_phase = STANDING  # the standing pose finishes the extension at the bounded target rate
            rise_stage[c] = JUST_ROSE
            rise_stood_timer[c] = 0.0
        elif support_all > 0.15 and wp.length(com_vel) > 0.6:
            new_phase = FALLING
        elif phase_time > LIFT_TIMEOUT:
            new_phase = SETTLING

    knock_speed = RISE_KNOCK_SPEED
    if new_phase == ROLLING and rise_stage[c] <= 1:
        # the roll drops the body onto its front on purpose, and the push-up starts while it lands
        knock_speed = 2.0 * RISE_KNOCK_SPEED
    if (new_phase == ROLLING or new_phase == CRAWLING) and phase == new_phase and wp.length(com_vel) > knock_speed:
        new_phase = FALLING  # knocked over mid-rise (a push, a blast, another body): settle and start again

    if use_ik == 1 and (new_phase == ROLLING or new_phase == CRAWLING or new_phase == LIFTING):
        # -- map the model onto the body (§5): pelvis pose from the model, two-link IK for every limb.
        pitch = rise_pitch_cmd[c]
        cmd = rise_pelvis_cmd[c]
        # the commanded trunk faces the pelvis's own heading, turned toward the rise heading by at most YAW_LEAD:
        # the joint targets are relative to the pelvis as it is, so a pelvis yawed off the rise heading would move
        # every commanded point about it (measured in phase 2: 15-30 deg of yaw, and the pelvis drifted sideways
        # off the feet with its goal 9 cm the other way)
        h_p = heading_of(qP)
        yaw = wp.clamp(wp.atan2(wp.cross(h_p, h)[2], wp.dot(h_p, h)), -YAW_LEAD, YAW_LEAD)
        h_cmd = wp.quat_rotate(wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw), h_p)
        qD = trunk_rotation(h_cmd, pitch)
        fwd = wp.quat_rotate(qD, wp.vec3(1.0, 0.0, 0.0))
        for i in range(2):
            sgn = 1.0 - 2.0 * float(i)
            if legs_joint == 2:
                k0 = HIP_L + 7 * i
                desired[k0 + 0] = 0.1
                desired[k0 + 3] = 0.3
                desired[k0 + 4] = 0.4
                continue
            if legs_joint == 1:
                k0 = HIP_L + 7 * i
                desired[k0 + 0] = 1.45
                desired[k0 + 1] = 0.12
                desired[k0 + 3] = 1.75
                desired[k0 + 4] = 0.4
                continue
            hip_p = cmd + wp.quat_rotate(qD, wp.vec3(0.0, sgn * hip_y, 0.0))
            ankle = rise_limb_target[c, 2 + i]
            pole = _swivel(fwd, ankle - hip_p, sgn * style[c, S_KNEE_SWIVEL])
            flex, abduct, rot, knee, _shin_dir = limb_ik(hip_p, ankle, thigh, shin, qD, pole, sgn, -1.0)
            k0 = HIP_L + 7 * i
            desired[k0 + 0] = flex
            desired[k0 + 1] = abduct
            desired[k0 + 2] = rot
            desired[k0 + 3] = knee
            # the ankle holds the foot flat under the *commanded* shin, so it stiffens the shin's lean (a
            # flat-foot target from the measured shin would leave the body balanced on a free pivot)
            qd_hip = c * QD_COUNT + 6 + k0
            shin_q = qD
            for k in range(4):
                shin_q = shin_q * wp.quat_from_axis_angle(joint_axis[qd_hip + k], desired[k0 + k])
            # flat along the toe direction the foot was planted with (turned to the rise heading instead, a foot
            # planted toes-out twists on the ground and turns the body: measured, 15-30 deg of yaw in phase 2,
            # the pelvis then drifting sideways off the feet)
            toes = rise_foot_heading[c, i]
            if wp.length(toes) < 0.5:
                toes = h
            a0, a1, a2 = ankle_angles(shin_q, flat_foot(toes), sgn)
            if new_phase == CRAWLING:
                # phase 1 keeps the shins back: its low pelvis goal over the feet, tracked with the ankles' full
                # 40 deg, carried the knees and the CoM forward past the feet of a body folded over them (it fell
                # on its face, measured); at 25 deg the stop holds the shins and the body settles back over its feet
                a0 = wp.min(a0, CRAWL_ANKLE_MAX)
            desired[k0 + 4] = a0
            desired[k0 + 5] = a1
            desired[k0 + 6] = a2
        for i in range(2):
            sgn = 1.0 - 2.0 * float(i)
            k0 = SHOULDER_L + 4 * i
            mode = rise_limb_mode[c, i]
            if mode == LIMB_FREE and new_phase == LIFTING:
                continue
            if mode == LIMB_FREE:
                desired[k0 + 0] = 0.1
                desired[k0 + 1] = 0.08
                desired[k0 + 3] = 0.25
            else:
                q_chest = wp.transform_get_rotation(body_q_in[base + CHEST])
                chest_des = q_chest
                shoulder = _shoulder_point(body_q_in, joint_X_p, base, i)
                if push_arms == 1 and mode == LIMB_PLANTED:
                    # the push straightens the arm along its present line from the palm (a shoulder goal straight
                    # above a palm that is behind the shoulder shoves the palm back: it slid 0.4 m, measured);
                    # the legs bring the body back over the hands
                    # the arms straighten as the knees come under the hips (pushed first, the body went up
                    # as a plank on its toes and the legs could no longer fold under it: measured)
                    q_hips = 0.5 * (joint_q_in[c * COORD_COUNT + 7 + HIP_L] + joint_q_in[c * COORD_COUNT + 7 + HIP_R])
                    ext = HK_ARM_EXT0 + (HK_ARM_EXT - HK_ARM_EXT0) * smoothstep((q_hips - 0.3) / 0.8)
                    shoulder = _push_shoulder(
                        rise_limb_target[c, i] + wp.vec3(0.0, 0.0, r_hand), shoulder, ext * (upper_arm + reach), h
                    )
                else:
                    # the shoulder and chest where the commanded pelvis pose would carry them (the spine may bend)
                    dq = qD * wp.quat_inverse(qP)
                    chest_des = dq * q_chest
                    shoulder = cmd + wp.quat_rotate(dq, shoulder - P)
                target = rise_limb_target[c, i]
                if mode == LIMB_SWING:
                    target = bezier(rise_limb_from[c, i], target, style[c, S_SWING], smoothstep(rise_limb_t[c, i]))
                target = target + wp.vec3(0.0, 0.0, r_hand)
                elbow_back = float(0.0)
                if push_arms == 1:
                    elbow_back = HK_ELBOW_BACK
                    if mode == LIMB_SWING and rise_limb_t[c, i] < 1.0:
                        # the palm hovers over the ground until it is over its goal (dragged on the ground,
                        # friction stops it short); once the swing's time is up it comes down where it is (a goal
                        # out of reach kept it hovering: a tall body's palms stayed 0.3-0.45 m up, elbows folded,
                        # until the placing timeout, and its push-up then ran out of time with the chest low)
                        tip = tip_l
                        if i == 1:
                            tip = tip_r
                        off = wp.length(_horizontal(tip - rise_limb_target[c, i]))
                        target = target + wp.vec3(0.0, 0.0, HK_HOVER * wp.clamp(off / 0.15, 0.0, 1.0))
                desired = _arm_ik(
                    shoulder,
                    target,
                    chest_des,
                    sgn,
                    style[c, S_ELBOW_SWIVEL],
                    upper_arm,
                    reach,
                    k0,
                    desired,
                    elbow_back,
                )
        # head up to look where it is going while the trunk is pitched
        desired[NECK_FLEX] = -0.7 * wp.sin(pitch)

    # still rising after this tick's transitions (a tick that ends the rise, e.g. knocked over, is not rise time)
    rising = int(new_phase == ROLLING or new_phase == CRAWLING or new_phase == LIFTING)
    if rising == 1:
        # style layer (§5.1): secondary sway and looking around on the trunk and head only, so the limbs'
        # primary balance constraints are untouched
        phase_c = float(c) * 1.37
        desired[LUMBAR_BEND] = desired[LUMBAR_BEND] + style[c, S_SWAY] * wp.sin(1.7 * t + phase_c)
        desired[NECK_TWIST] = desired[NECK_TWIST] + style[c, S_LOOK] * wp.sin(0.9 * t + 2.0 * phase_c)

    # ------------------------------------------------------------------ phase bookkeeping
    if new_phase != phase:
        phase_time = 0.0
        if new_phase == SETTLING:
            rest_timer = 0.0
    phase_out[c] = new_phase
    phase_time_out[c] = phase_time
    rest_timer_out[c] = rest_timer
    com_out[c] = com
    com_vel_out[c] = com_vel
    tilt_out[c] = tilt
    support_distance_out[c] = support

    if new_phase == FALLING:
        tone = falling_tone
    elif new_phase == SETTLING or new_phase == RESTING:
        tone = resting_tone
    elif new_phase == QUARANTINED:
        tone = 0.0

    # ------------------------------------------------------------------ support: gravity compensation (§6)
    weight = wp.vec4(0.0)
    knee_support = wp.vec2(0.0)
    bearing = int(0)
    foot_l = wp.transform_get_translation(body_q_in[base + FOOT_L])
    foot_r = wp.transform_get_translation(body_q_in[base + FOOT_R])
    feet_share = float(1.0)
    gc_scale = float(1.0)
    if new_phase == CRAWLING or (new_phase == ROLLING and rise_stage[c] >= 1):
        bearing = 1
        n_planted = float(0.0)
        hands = wp.vec3(0.0)
        for i in range(2):
            if rise_limb_mode[c, i] == LIMB_PLANTED:
                n_planted += 1.0
                hands += rise_limb_target[c, i]
        knees = 0.5 * (
            wp.transform_get_translation(body_q_in[base + SHIN_L])
            + wp.transform_get_translation(body_q_in[base + SHIN_L + 3])
        )
        rear = 0.5 * (foot_l + foot_r)
        if new_phase == ROLLING and (rise_stage[c] == 1 or rise_tuck[c] < TUCK_KNEES_BEAR):
            # on hands and knees (in the tuck until the feet are on their way down); also while the hands are still
            # swinging into place, or the feet's chains would get the whole weight
            rear = knees
            knee_support = wp.vec2(1.0, 1.0)
        if n_planted > 0.0:
            hands = hands / n_planted
            # the share of the weight on the hands grows as the CoM gets closer to them
            hand_share = _pair_split(com, rear, hands)
            for i in range(2):
                if rise_limb_mode[c, i] == LIMB_PLANTED:
                    weight[i] = hand_share / n_planted
            feet_share = 1.0 - hand_share
    elif new_phase == LIFTING:
        bearing = 1
    elif new_phase == STANDING and rise_stage[c] == JUST_ROSE and phase_time < 1.5:
        # just stood up: the support fades out over 1.5 s, after which the PD pose and the ankle strategy hold
        # the stance alone (held longer, it makes the feet creep sideways: measured)
        bearing = 1
        gc_scale = 1.0 - phase_time / 1.5
    if bearing == 1:
        right = _pair_split(com, foot_l, foot_r)
        # only a leg on the ground bears: a support torque (Jᵀ F) on a leg in the air spins its light foot
        # (a child-sized body landing from the roll with one leg still crossed over: ~500 rad/s in one substep)
        touch_l = _leg_touches(
            body_q_in,
            base,
            0,
            knee_support[0],
            body_shape_offset[c, FOOT_L],
            body_half_extent[c, FOOT_L],
            body_half_extent[c, SHIN_L][0],
        )
        touch_r = _leg_touches(
            body_q_in,
            base,
            1,
            knee_support[1],
            body_shape_offset[c, FOOT_R],
            body_half_extent[c, FOOT_R],
            body_half_extent[c, SHIN_L + 3][0],
        )
        if touch_l == 0 and touch_r == 1:
            right = 1.0
        elif touch_l == 1 and touch_r == 0:
            right = 0.0
        elif touch_l == 0 and touch_r == 0:
            feet_share = 0.0
        weight[2] = feet_share * (1.0 - right)
        weight[3] = feet_share * right
    ff = vec31()
    if bearing == 1:
        ff = _support_torques(
            c,
            body_q_in,
            body_com,
            body_mass,
            joint_X_p,
            joint_axis,
            joint_q_in,
            com,
            # weight support plus CoM damping: without the damping the weight support adds to the legs'
            # extension and the body overshoots the top of a rise (a hop). The damping is capped: the push-up
            # starts while the roll's landing is still moving (up to 4 m/s), and 12 v of that through the limbs'
            # Jacobians spun a light foot to ~1,700 rad/s on a strong character (its torque clamp let it through)
            mass * (wp.vec3(0.0, 0.0, 9.81) - _clamp_length(12.0 * com_vel, SUPPORT_DAMP_MAX)),
            weight,
            knee_support,
        )
        ff = gc_scale * ff

    if new_phase == STANDING:
        # Standing balance (ankle strategy): tilt the body back over the feet centre.
        fwd_s = heading_of(qP)
        left = wp.vec3(-fwd_s[1], fwd_s[0], 0.0)
        e = com - _sole_centre(body_q_in, base, fwd_s, body_shape_offset[c, FOOT_L][0])
        ex = wp.dot(e, fwd_s)
        ey = wp.dot(e, left)
        vx = wp.dot(com_vel, fwd_s)
        vy = wp.dot(com_vel, left)
        pitch_b = wp.clamp(-(balance_gain * ex + balance_damping * vx), -0.4, 0.4)
        roll_b = wp.clamp(-(balance_gain * ey + balance_damping * vy), -0.3, 0.3)
        # soft knees: a knee locked at its limit turns every extension into a jolt (the body hops)
        for i in range(2):
            desired[HIP_L + 7 * i] = 0.05
            desired[HIP_L + 7 * i + 3] = 0.1
        desired[ANKLE_FLEX_L] = 0.05 + pitch_b
        desired[ANKLE_FLEX_R] = 0.05 + pitch_b
        desired[ANKLE_INVERT_L] = roll_b
        desired[ANKLE_INVERT_R] = -roll_b
        # "stood up": pelvis >= 0.9 standing height, torso within 15 deg, CoM inside the feet polygon, for 2 s
        if P[2] >= 0.9 * stand_h and tilt <= 0.2618 and support <= 0.0:
            rise_stood_timer[c] = rise_stood_timer[c] + dt
        else:
            rise_stood_timer[c] = 0.0
        if (
            rise_stood_timer[c] >= STOOD_HOLD
            and metrics_in[c, M_TIME_STOOD] < 0.0
            and metrics_in[c, M_TIME_FALLEN] >= 0.0
        ):
            metrics_out[c, M_TIME_STOOD] = t - STOOD_HOLD

    if rising == 1:
        metrics_out[c, M_RISE_TIME] = metrics_out[c, M_RISE_TIME] + dt
        if support_all <= 0.0:
            metrics_out[c, M_BALANCED] = metrics_out[c, M_BALANCED] + dt

    # Support slip: for each interval in which a limb is a support, the farthest its contact point (palm, sole
    # centre) drifts on the ground plane from where it was planted; the metric sums the intervals. (Before, the
    # path length of the forearm's and the foot's centre counted jitter and a forearm turning about its planted
    # palm, and the feet counted through the push-up and the tuck: ~4 m of "slip" in every rise from the ground.)
    # The roll (phase 0, stage 0) has no supports (its limb modes are left from the last attempt); in the push-up
    # the knees bear and the feet drag behind them, and in the tuck the feet swing forward under the body until
    # they come down: only then are they supports.
    hands_bear = int(rising)
    feet_bear = int(rising)
    if new_phase == ROLLING and rise_stage[c] == 0:
        hands_bear = 0
    if new_phase == ROLLING and (rise_stage[c] <= 1 or rise_tuck[c] < TUCK_T0 + TUCK_GAP + 2.0 * TUCK_SWING):
        feet_bear = 0
    for i in range(4):
        bears = hands_bear
        if i >= 2:
            bears = feet_bear
        if bears == 1 and rise_limb_mode[c, i] == LIMB_PLANTED:
            point = tip_l
            if i == 1:
                point = tip_r
            if i >= 2:
                foot = FOOT_L + 3 * (i - 2)
                point = wp.transform_point(
                    body_q_in[base + foot], body_shape_offset[c, foot] - wp.vec3(0.0, 0.0, body_half_extent[c, foot][2])
                )
            drift = float(0.0)
            if rise_slip[c, i] < 0.0:
                rise_slip_anchor[c, i] = point
            else:
                drift = wp.length(_horizontal(point - rise_slip_anchor[c, i]))
            if drift > rise_slip[c, i]:
                metrics_out[c, M_SLIP] = metrics_out[c, M_SLIP] + drift - wp.max(rise_slip[c, i], 0.0)
                rise_slip[c, i] = drift
        else:
            rise_slip[c, i] = -1.0

    peak, violated = _apply_pd(
        c,
        desired,
        tone,
        ff,
        target_rate * dt,
        joint_q_in,
        joint_qd_in,
        dof_kp,
        dof_kd,
        dof_torque_limit,
        dof_lower,
        dof_upper,
        joint_f_out,
        dof_target_out,
        dof_torque_out,
    )
    if new_phase != QUARANTINED:
        metrics_out[c, M_PEAK_TORQUE] = wp.max(metrics_out[c, M_PEAK_TORQUE], peak)
        metrics_out[c, M_LIMIT_TIME] = metrics_out[c, M_LIMIT_TIME] + violated * dt


def update_characters(model, state_in, state_out, control):
    """Measures every character, advances its phase, runs the rise controller and applies its PD torques."""
    det = model.detection_config
    drv = model.drive_config
    rise = state_in.rise
    wp.launch(
        _update_characters,
        dim=model.character_count,
        inputs=[
            model.physics.body_com,
            model.physics.joint_X_p,
            model.physics.joint_axis,
            model.body_mass,
            model.body_half_extent,
            model.body_shape_offset,
            model.character_stand_pelvis_height,
            model.character_limb_length,
            model.style,
            model.dof_kp,
            model.dof_kd,
            model.dof_torque_limit,
            model.dof_lower,
            model.dof_upper,
            math.radians(det.fall_tilt_deg),
            det.fall_com_margin,
            det.rest_linear_speed,
            det.rest_angular_speed,
            det.rest_window,
            det.unstable_speed,
            drv.falling_tone,
            drv.resting_tone,
            drv.balance_gain,
            drv.balance_damping,
            drv.target_rate,
            int(model.rise_enabled),
            int(model.com_mapping),
            # separate worlds: other characters' positions are not this one's surroundings
            int(model.physics_config.shared_world and model.character_count > 1),
            model.dt,
            state_in.time,
            state_in.physics.body_q,
            state_in.physics.body_qd,
            state_in.physics.joint_q,
            state_in.physics.joint_qd,
            state_in.phase,
            state_in.phase_time,
            state_in.rest_timer,
            state_in.metrics,
            rise.heading,
            rise.pelvis_cmd,
            rise.pitch_cmd,
            rise.limb_target,
            rise.limb_from,
            rise.limb_t,
            rise.limb_mode,
            rise.stage,
            rise.best,
            rise.stall,
            rise.stood_timer,
            rise.roll_top,
            rise.push_from_roll,
            rise.tuck,
            rise.lift_start,
            rise.lift_spine,
            rise.lift_bias,
            rise.foot_heading,
            rise.slip_anchor,
            rise.slip,
        ],
        outputs=[
            state_out.time,
            state_out.phase,
            state_out.phase_time,
            state_out.rest_timer,
            state_out.com,
            state_out.com_vel,
            state_out.tilt,
            state_out.support_distance,
            state_out.metrics,
            control.physics.joint_f,
            control.dof_target,
            control.dof_torque,
        ],
        device=model.device,
    )
