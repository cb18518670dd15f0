"""Paper phase 0, last part: the tuck, from hands and knees to a crouch over the feet.

The legs swing their feet forward under the body (knee up and folded, then the foot down flat with the shin
forward; both nearly together, ``tuck_gap``), the hands staying planted, the back rounded. The schedule runs on a
step clock that runs ``tuck_hop_rate`` times faster while the body is slow, so the feet hop in, and falls back
to real time while the body moves. From the crouch phase 2 rises; if the clock runs out first, phase 1 takes
over with the feet planted where they are.
"""

from __future__ import annotations

import warp as wp

from ..phases import RisePhase
from ..rise_params import RiseParam as RP
from .common import ABDOMEN, BODY_COUNT, CHEST, THIGH_L, heading_of
from .indices import ARM_DOFS, LEG_DOFS, Dof, Limb, LimbMode, Style
from .mapping import arm_ik, shoulder_point
from .measure import Measurement
from .phase_crawl import crawl_enter
from .rise import smoothstep
from .types import CharacterModel, RiseWork, vec31

wp.set_module_options({"enable_backward": False})


@wp.func
def tuck_legs(c: int, mdl: CharacterModel, tk: float, desired: vec31):
    """The legs' schedule at step clock ``tk`` [s]. Returns (desired, the left leg's foot-down progress)."""
    p = mdl.params
    thigh = mdl.limb_length[c, Limb.THIGH]
    # the folded knee comes up under the trunk only so far before the thigh meets the belly: a thick thigh or
    # trunk stops it sooner, and a hip driven on past that pries the trunk up and back off the hands
    clear = (mdl.body_half_extent[c, THIGH_L][0] + mdl.body_half_extent[c, ABDOMEN][0]) / thigh
    up_hip = p[c, RP.TUCK_UP_HIP] - p[c, RP.TUCK_UP_HIP_GIRTH] * wp.max(clear - p[c, RP.TUCK_CLEAR_NOMINAL], 0.0)
    kneel_hip = p[c, RP.TUCK_KNEEL_HIP]
    kneel_knee = p[c, RP.TUCK_KNEEL_KNEE]
    up_knee = p[c, RP.TUCK_UP_KNEE]
    swing = p[c, RP.TUCK_SWING]
    left_down = float(0.0)
    for i in range(2):
        k0 = Dof.HIP_FLEX_L + LEG_DOFS * i
        t_leg = tk - p[c, RP.TUCK_T0] - float(1 - i) * p[c, RP.TUCK_GAP]  # the right leg (i = 1) first
        l_up = smoothstep(t_leg / swing)  # knee up and folded under
        l_down = smoothstep((t_leg - swing) / swing)  # foot forward and down, flat
        desired[k0 + 0] = kneel_hip + (up_hip - kneel_hip) * l_up + (p[c, RP.TUCK_DOWN_HIP] - up_hip) * l_down
        desired[k0 + 1] = (
            p[c, RP.TUCK_KNEEL_ABDUCT] + p[c, RP.TUCK_UP_ABDUCT] * l_up + p[c, RP.TUCK_DOWN_ABDUCT] * l_down
        )
        desired[k0 + 3] = kneel_knee + (up_knee - kneel_knee) * l_up + (p[c, RP.TUCK_DOWN_KNEE] - up_knee) * l_down
        down_ankle = p[c, RP.TUCK_DOWN_ANKLE] - p[c, RP.TUCK_DOWN_ANKLE_FROM]
        desired[k0 + 4] = p[c, RP.TUCK_KNEEL_ANKLE] + p[c, RP.TUCK_UP_ANKLE] * l_up + down_ankle * l_down
        if i == 0:
            left_down = l_down
    return desired, left_down


@wp.func
def tuck_arms(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    left_down: float,
    desired: vec31,
):
    """The arms keep the hands where they are planted; as the feet come down they straighten along their
    present line, which pushes the body back over the feet (without it, half the hops ended curled up with the
    pelvis level and the feet on their toe tips behind). The IK's chest is the chest turned back toward its
    heading when the tuck began: from the chest as it is, the arms follow any yaw of the trunk about the planted
    hands (one shoulder flexed to 2.8 rad while the other went to 0.5, and the body tipped onto its side)."""
    p = mdl.params
    base = c * BODY_COUNT
    upper_arm = mdl.limb_length[c, Limb.UPPER_ARM]
    q_chest = wp.transform_get_rotation(body_q[base + CHEST])
    hc = heading_of(q_chest)
    h_ref = mem.tuck_heading[c]
    hold = p[c, RP.TUCK_YAW_HOLD]
    yaw = wp.clamp(wp.atan2(wp.cross(hc, h_ref)[2], wp.dot(hc, h_ref)), -hold, hold)
    q_chest = wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw) * q_chest
    for i in range(2):
        sgn = 1.0 - 2.0 * float(i)
        target = mem.limb_target[c, i] + wp.vec3(0.0, 0.0, m.r_hand)
        shoulder = shoulder_point(body_q, mdl.joint_X_p, base, i)
        line = shoulder - target
        arm_now = wp.length(line)
        if arm_now > 1.0e-3:
            arm_goal = arm_now + (p[c, RP.TUCK_ARM_EXT] * (upper_arm + m.reach) - arm_now) * left_down
            shoulder = target + line * (wp.max(arm_goal, arm_now) / arm_now)
        desired = arm_ik(
            shoulder,
            target,
            q_chest,
            sgn,
            mdl.style[c, Style.ELBOW_SWIVEL],
            upper_arm,
            m.reach,
            Dof.SHOULDER_FLEX_L + ARM_DOFS * i,
            desired,
            0.0,
            p[c, RP.PUSH_ELBOW_OUT],
            p[c, RP.PUSH_ELBOW_FLARE],
        )
    return desired


@wp.func
def tuck_step(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    speed: float,
    attempt_time: float,
    on_side: int,
    new_phase: int,
    dt: float,
    desired: vec31,
):
    """One tick of the tuck. Returns (new phase: TUCK, LIFTING, CRAWLING or SETTLING; desired)."""
    p = mdl.params
    tk = mem.tuck_clock[c]
    fast = float(0.0)
    if wp.length(m.com_vel) < p[c, RP.TUCK_HOP_SPEED]:
        fast = p[c, RP.TUCK_HOP_RATE] * speed
    tk = wp.min(p[c, RP.TUCK_TIME], tk + (1.0 + fast) * dt)
    mem.tuck_clock[c] = tk
    desired, left_down = tuck_legs(c, mdl, tk, desired)
    desired[Dof.LUMBAR_FLEX] = p[c, RP.TUCK_LUMBAR]
    desired[Dof.THORAX_FLEX] = p[c, RP.TUCK_THORAX]
    if (
        left_down > p[c, RP.TUCK_LIFT_DOWN]
        and m.support < p[c, RP.TUCK_LIFT_SUPPORT]
        and wp.length(m.com_vel) < p[c, RP.TUCK_LIFT_SPEED]
    ):
        # balanced over the feet alone: phase 2 (the hands are released)
        new_phase = RisePhase.LIFTING
        mem.heading[c] = heading_of(m.pelvis_q)
        for i in range(2):
            mem.limb_mode[c, i] = LimbMode.FREE
    desired[Dof.NECK_FLEX] = p[c, RP.TUCK_NECK]
    desired = tuck_arms(c, mdl, mem, m, body_q, left_down, desired)
    if new_phase != RisePhase.LIFTING:
        if tk >= p[c, RP.TUCK_TIME]:
            new_phase = RisePhase.CRAWLING
            crawl_enter(c, mem, m, body_q)
        elif (
            attempt_time > p[c, RP.ROLL_TIMEOUT] + p[c, RP.TUCK_TIMEOUT_EXTRA]
            or m.pelvis[2] < mdl.limb_length[c, Limb.ANKLE_HEIGHT] + p[c, RP.TUCK_LOW_PELVIS]
            or on_side == 1
        ):
            new_phase = RisePhase.SETTLING
    return new_phase, desired
