"""Model → joint targets (§5): the commanded pelvis pose and limb contact targets become joint angles by
analytic two-link IK (legs, arms), with swivel (pole) directions from the style, and flat feet by the ankles."""

from __future__ import annotations

import warp as wp

from ..phases import RisePhase
from ..rise_params import RiseParam as RP
from .common import BODY_COUNT, CHEST, COORD_COUNT, QD_COUNT, UPPER_ARM_L, heading_of, horizontal
from .indices import ARM_BODIES, ARM_DOFS, LEG_DOFS, Dof, Limb, LimbMode, Style
from .measure import Measurement, palm_tip
from .rise import ankle_angles, bezier, flat_foot, limb_ik, smoothstep, trunk_rotation
from .types import CharacterModel, RiseWork, vec31

wp.set_module_options({"enable_backward": False})

LEGS_IK = wp.constant(0)
"""``legs`` mode of :func:`map_model`: the legs follow the model by IK."""
LEGS_KNEES_UNDER = wp.constant(1)
"""... the knees are drawn under the hips (hands and knees)."""
LEGS_OUT_BEHIND = wp.constant(2)
"""... the legs stay out behind (while the hands are placed)."""


@wp.func
def swivel(pole: wp.vec3, axis: wp.vec3, angle: float):
    """Rotates a pole direction about the limb axis (the paper's swivel-plane style parameter)."""
    n = wp.length(axis)
    if n < 1.0e-6 or angle == 0.0:
        return pole
    return wp.quat_rotate(wp.quat_from_axis_angle(axis / n, angle), pole)


@wp.func
def shoulder_point(body_q: wp.array[wp.transform], joint_X_p: wp.array[wp.transform], base: int, i: int):
    """World position of shoulder ``i`` (0 left, 1 right) [m]: the upper arm's joint anchor on the chest."""
    return wp.transform_point(
        body_q[base + CHEST], wp.transform_get_translation(joint_X_p[base + UPPER_ARM_L + ARM_BODIES * i])
    )


@wp.func
def push_shoulder(palm: wp.vec3, shoulder: wp.vec3, arm_len: float, heading: wp.vec3, slant_max: float):
    """Shoulder goal of a planted arm that pushes [m]: ``arm_len`` from the palm along the arm's present
    horizontal slant (a goal straight above a palm behind the shoulder shoves the palm back: it slid 0.4 m,
    measured); the legs bring the body over the hands."""
    across = horizontal(shoulder - palm)
    back = wp.dot(across, heading)
    if back < 0.0:
        # a palm ahead of its shoulder pushes the body back (measured: it drifted back ~0.5 m/s and the palms
        # ended 0.6 m ahead): that part of the slant is not kept, the shoulder is aimed over the palm
        across = across - back * heading
    n = wp.length(across)
    max_length = slant_max * arm_len
    if n > max_length:
        across = across * (max_length / n)
    return palm + across + wp.vec3(0.0, 0.0, wp.sqrt(arm_len * arm_len - wp.dot(across, across)))


@wp.func
def arm_ik(
    shoulder: wp.vec3,
    target: wp.vec3,
    chest: wp.quat,
    sgn: float,
    swivel_angle: float,
    upper_arm: float,
    reach: float,
    k0: int,
    desired: vec31,
    elbow_back: float,
    elbow_out: float,
    elbow_flare: float,
):
    """Writes the shoulder and elbow angles that put the palm at ``target`` into ``desired`` (from DoF ``k0``).

    Elbows point toward the feet and a little out (``elbow_out``; push-up elbows: toward the back they would
    wing up); the style's swivel angle turns them about the shoulder-to-palm axis. ``elbow_back`` tilts them
    toward the back and out (``elbow_flare``): a prone body's hand beside the chest is only reachable with the
    elbow up (flat on the floor the elbow would have to fold past its limit).
    """
    elbow_dir = (
        -wp.quat_rotate(chest, wp.vec3(0.0, 0.0, 1.0))
        + elbow_out * sgn * wp.quat_rotate(chest, wp.vec3(0.0, 1.0, 0.0))
        + elbow_back
        * (
            elbow_flare * sgn * wp.quat_rotate(chest, wp.vec3(0.0, 1.0, 0.0))
            - wp.quat_rotate(chest, wp.vec3(1.0, 0.0, 0.0))
        )
    )
    pole = swivel(elbow_dir, target - shoulder, -sgn * swivel_angle)
    flex, abduct, rot, elbow, _forearm_dir = limb_ik(shoulder, target, upper_arm, reach, chest, pole, sgn, 1.0)
    desired[k0 + 0] = flex
    desired[k0 + 1] = abduct
    desired[k0 + 2] = rot
    desired[k0 + 3] = elbow
    return desired


@wp.func
def map_legs(
    c: int, mdl: CharacterModel, mem: RiseWork, new_phase: int, legs: int, cmd: wp.vec3, qD: wp.quat, desired: vec31
):
    """Leg joint targets: a fixed pose (``legs``), or two-link IK from the commanded hips to the planted ankles
    with the ankles holding each foot flat under the *commanded* shin (a flat-foot target from the measured
    shin would leave the body balanced on a free pivot)."""
    p = mdl.params
    h = mem.heading[c]
    fwd = wp.quat_rotate(qD, wp.vec3(1.0, 0.0, 0.0))
    for i in range(2):
        sgn = 1.0 - 2.0 * float(i)
        k0 = Dof.HIP_FLEX_L + LEG_DOFS * i
        if legs == LEGS_OUT_BEHIND:
            desired[k0 + 0] = p[c, RP.PUSH_LEGS_OUT_HIP]
            desired[k0 + 3] = p[c, RP.PUSH_LEGS_OUT_KNEE]
            desired[k0 + 4] = p[c, RP.PUSH_LEGS_OUT_ANKLE]
            continue
        if legs == LEGS_KNEES_UNDER:
            desired[k0 + 0] = p[c, RP.PUSH_KNEES_HIP]
            desired[k0 + 1] = p[c, RP.PUSH_KNEES_ABDUCT]
            desired[k0 + 3] = p[c, RP.PUSH_KNEES_KNEE]
            desired[k0 + 4] = p[c, RP.PUSH_KNEES_ANKLE]
            continue
        hip_p = cmd + wp.quat_rotate(qD, wp.vec3(0.0, sgn * mdl.limb_length[c, Limb.HIP_Y], 0.0))
        ankle = mem.limb_target[c, 2 + i]
        pole = swivel(fwd, ankle - hip_p, sgn * mdl.style[c, Style.KNEE_SWIVEL])
        thigh = mdl.limb_length[c, Limb.THIGH]
        shin = mdl.limb_length[c, Limb.SHIN]
        flex, abduct, rot, knee, _shin_dir = limb_ik(hip_p, ankle, thigh, shin, qD, pole, sgn, -1.0)
        desired[k0 + 0] = flex
        desired[k0 + 1] = abduct
        desired[k0 + 2] = rot
        desired[k0 + 3] = knee
        qd_hip = c * QD_COUNT + 6 + k0
        shin_q = qD
        for k in range(4):
            shin_q = shin_q * wp.quat_from_axis_angle(mdl.joint_axis[qd_hip + k], desired[k0 + k])
        # flat along the toe direction the foot was planted with (turned to the rise heading instead, a foot
        # planted toes-out twists on the ground and turns the body: measured, 15-30 deg of yaw in phase 2)
        toes = mem.foot_heading[c, i]
        if wp.length(toes) < 0.5:
            toes = h
        a0, a1, a2 = ankle_angles(shin_q, flat_foot(toes), sgn)
        if new_phase == RisePhase.CRAWLING:
            # phase 1 keeps the shins back: its low pelvis goal over the feet, tracked with the ankles' full
            # 40 deg, carried the knees and the CoM forward past the feet of a body folded over them (it fell on
            # its face, measured); at 25 deg the stop holds the shins and the body settles back over its feet
            a0 = wp.min(a0, p[c, RP.CRAWL_ANKLE_MAX])
        desired[k0 + 4] = a0
        desired[k0 + 5] = a1
        desired[k0 + 6] = a2
    return desired


@wp.func
def map_arms(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    joint_q: wp.array[float],
    new_phase: int,
    push_arms: int,
    cmd: wp.vec3,
    qD: wp.quat,
    desired: vec31,
):
    """Arm joint targets: a free arm hangs (or, in phase 2, keeps what the phase set); a planted or swinging
    hand is reached by IK from where the commanded pelvis pose carries the shoulder, or, in a push-up, from a
    shoulder goal straightened along the arm's present line (``push_shoulder``)."""
    p = mdl.params
    base = c * BODY_COUNT
    h = mem.heading[c]
    upper_arm = mdl.limb_length[c, Limb.UPPER_ARM]
    arm = upper_arm + m.reach
    for i in range(2):
        sgn = 1.0 - 2.0 * float(i)
        k0 = Dof.SHOULDER_FLEX_L + ARM_DOFS * i
        mode = mem.limb_mode[c, i]
        if mode == LimbMode.FREE and new_phase == RisePhase.LIFTING:
            continue
        if mode == LimbMode.FREE:
            desired[k0 + 0] = p[c, RP.CRAWL_FREE_SHOULDER]
            desired[k0 + 1] = p[c, RP.CRAWL_FREE_ABDUCT]
            desired[k0 + 3] = p[c, RP.CRAWL_FREE_ELBOW]
        else:
            q_chest = wp.transform_get_rotation(body_q[base + CHEST])
            chest_des = q_chest
            shoulder = shoulder_point(body_q, mdl.joint_X_p, base, i)
            if push_arms == 1 and mode == LimbMode.PLANTED:
                # the arms straighten as the knees come under the hips (pushed first, the body went up as a
                # plank on its toes and the legs could no longer fold under it: measured)
                q0 = c * COORD_COUNT + 7
                q_hips = 0.5 * (joint_q[q0 + Dof.HIP_FLEX_L] + joint_q[q0 + Dof.HIP_FLEX_R])
                ext0 = p[c, RP.PUSH_ARM_EXT0]
                ramp = smoothstep((q_hips - p[c, RP.PUSH_HIPS_FROM]) / p[c, RP.PUSH_HIPS_SPAN])
                ext = ext0 + (p[c, RP.PUSH_ARM_EXT] - ext0) * ramp
                palm = mem.limb_target[c, i] + wp.vec3(0.0, 0.0, m.r_hand)
                shoulder = push_shoulder(palm, shoulder, ext * arm, h, p[c, RP.PUSH_SLANT_MAX])
            else:
                # the shoulder and chest where the commanded pelvis pose would carry them (the spine may bend)
                dq = qD * wp.quat_inverse(m.pelvis_q)
                chest_des = dq * q_chest
                shoulder = cmd + wp.quat_rotate(dq, shoulder - m.pelvis)
            target = mem.limb_target[c, i]
            if mode == LimbMode.SWING:
                t_s = smoothstep(mem.limb_t[c, i])
                target = bezier(mem.limb_from[c, i], target, mdl.style[c, Style.SWING_HEIGHT], t_s)
            target = target + wp.vec3(0.0, 0.0, m.r_hand)
            elbow_back = float(0.0)
            if push_arms == 1:
                elbow_back = p[c, RP.PUSH_ELBOW_BACK]
                if mode == LimbMode.SWING and mem.limb_t[c, i] < 1.0:
                    # the palm hovers until it is over its goal (dragged on the ground, friction stops it short);
                    # once the swing's time is up it comes down where it is (a goal out of reach kept a tall
                    # body's palms 0.3-0.45 m up until the placing timeout)
                    off = wp.length(horizontal(palm_tip(m, i) - mem.limb_target[c, i]))
                    hover = p[c, RP.PUSH_HOVER] * wp.clamp(off / p[c, RP.PUSH_HOVER_SPAN], 0.0, 1.0)
                    target = target + wp.vec3(0.0, 0.0, hover)
            desired = arm_ik(
                shoulder,
                target,
                chest_des,
                sgn,
                mdl.style[c, Style.ELBOW_SWIVEL],
                upper_arm,
                m.reach,
                k0,
                desired,
                elbow_back,
                p[c, RP.PUSH_ELBOW_OUT],
                p[c, RP.PUSH_ELBOW_FLARE],
            )
    return desired


@wp.func
def map_model(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    joint_q: wp.array[float],
    new_phase: int,
    legs: int,
    push_arms: int,
    desired: vec31,
):
    """Maps the low-dimensional model onto the body (§5): pelvis pose from the model, IK for every limb."""
    pitch = mem.pitch_cmd[c]
    cmd = mem.pelvis_cmd[c]
    h = mem.heading[c]
    # the commanded trunk faces the pelvis's own heading, turned toward the rise heading by at most yaw_lead:
    # the joint targets are relative to the pelvis as it is, so a pelvis yawed off the rise heading would move
    # every commanded point about it (measured in phase 2: 15-30 deg of yaw, the pelvis drifting off the feet)
    h_p = heading_of(m.pelvis_q)
    yaw_lead = mdl.params[c, RP.YAW_LEAD]
    yaw = wp.clamp(wp.atan2(wp.cross(h_p, h)[2], wp.dot(h_p, h)), -yaw_lead, yaw_lead)
    h_cmd = wp.quat_rotate(wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw), h_p)
    qD = trunk_rotation(h_cmd, pitch)
    desired = map_legs(c, mdl, mem, new_phase, legs, cmd, qD, desired)
    desired = map_arms(c, mdl, mem, m, body_q, joint_q, new_phase, push_arms, cmd, qD, desired)
    # head up to look where it is going while the trunk is pitched
    desired[Dof.NECK_FLEX] = mdl.params[c, RP.NECK_LOOK] * wp.sin(pitch)
    return desired
