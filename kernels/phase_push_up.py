"""Paper phase 0, second part: the push-up of a prone body onto hands and knees.

Both hands swing to beside the shoulders (push-up width), hovering until over their goals; then the arms push
the chest up while the knees are drawn under the hips. It ends on hands and knees (the tuck follows), or, after
a roll whose landing it started from, gives up early and rests on the front (tucked from a push-up that had not
raised the chest, the body fell onto its side: 1 of 62 such tucks rose; prone attempts' tucks rose 60 of 98).
"""

from __future__ import annotations

import warp as wp

from ..phases import RisePhase
from ..rise_params import RiseParam as RP
from .common import BODY_COUNT, CHEST, heading_of, horizontal, palm_down, step_toward
from .indices import Limb, LimbMode
from .limbs import plant_feet, start_swing, swing_clock
from .mapping import LEGS_KNEES_UNDER, LEGS_OUT_BEHIND, shoulder_point
from .measure import Measurement, palm_tip
from .phases import in_phase0
from .types import CharacterModel, RiseWork

wp.set_module_options({"enable_backward": False})


@wp.func
def push_up_start(
    c: int, mdl: CharacterModel, mem: RiseWork, m: Measurement, phase: int, body_q: wp.array[wp.transform]
):
    """Prone: fixes the rise frame and swings both hands beside the shoulders (paper phase 0)."""
    p = mdl.params
    P = m.pelvis
    mem.push_from_roll[c] = in_phase0(phase)  # after the roll's landing, not from rest (push_give_up)
    mem.push_best[c] = 0.0
    mem.push_stall[c] = 0.0
    h = wp.normalize(horizontal(m.long_axis) + wp.vec3(1.0e-4, 0.0, 0.0))
    mem.heading[c] = h
    mem.pelvis_cmd[c] = P
    mem.pitch_cmd[c] = m.pelvis_pitch
    lat = wp.cross(wp.vec3(0.0, 0.0, 1.0), h)
    shoulder_y = mdl.limb_length[c, Limb.SHOULDER_Y]
    shoulder_dz = mdl.limb_length[c, Limb.SHOULDER_Z] - m.stand_height
    for i in range(2):
        sgn = 1.0 - 2.0 * float(i)
        shoulder = P + wp.quat_rotate(m.pelvis_q, wp.vec3(0.0, sgn * shoulder_y, shoulder_dz))
        # beside the chest, push-up width: the palm can come no closer to a prone body's shoulder (0.12 m above
        # the ground) than ~0.3 m with the elbow within its range
        goal = horizontal(shoulder) + lat * (sgn * p[c, RP.PUSH_HAND_OUT]) - h * p[c, RP.PUSH_HAND_BACK]
        start_swing(c, i, mem, palm_tip(m, i), goal)
    plant_feet(c, c * BODY_COUNT, mem, body_q)
    mem.push_clock[c] = 0.0


@wp.func
def push_up_step(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    speed: float,
    new_phase: int,
    dt: float,
):
    """One tick of the push-up. Returns (sub-phase: PUSH_UP or TUCK, new phase, legs mode for the mapping)."""
    p = mdl.params
    base = c * BODY_COUNT
    P = m.pelvis
    sub = int(RisePhase.PUSH_UP)
    clock = mem.push_clock[c] + dt
    mem.push_clock[c] = clock
    upper_arm = mdl.limb_length[c, Limb.UPPER_ARM]
    arm = upper_arm + m.reach
    # the swing's targets move at the bounded target rate, so the palm lags them: a hand is planted (and the
    # push starts) only once its palm is where it was sent (or the wait times out)
    done = int(1)
    sh_z = 0.5 * (shoulder_point(body_q, mdl.joint_X_p, base, 0)[2] + shoulder_point(body_q, mdl.joint_X_p, base, 1)[2])
    for i in range(2):
        if mem.limb_mode[c, i] == LimbMode.SWING:
            tip = palm_tip(m, i)
            late = int(clock > p[c, RP.PUSH_PLACE_TIMEOUT])
            swing_clock(c, i, mdl, mem, speed, p[c, RP.PUSH_SWING], dt)
            off = wp.length(horizontal(tip - mem.limb_target[c, i]))
            near = int(
                off < p[c, RP.PUSH_PLACED] or (palm_down(tip, m.r_hand) == 1 and off < p[c, RP.PUSH_PLACED_DOWN])
            )
            if mem.limb_t[c, i] >= 1.0 and (near == 1 or late == 1):
                mem.limb_mode[c, i] = LimbMode.PLANTED
            else:
                done = 0
    # start pose: knees drawn under the hips (hands and knees), trunk level, toes tucked; the hips rise as the
    # thighs swing under the body (the legs stay out behind while the hands are placed)
    legs = LEGS_KNEES_UNDER
    if done == 0:
        legs = LEGS_OUT_BEHIND
    z_table = p[c, RP.PUSH_TABLE_THIGH] * mdl.limb_length[c, Limb.THIGH] + p[c, RP.PUSH_TABLE_OFFSET]
    goal = wp.vec3(P[0], P[1], z_table)
    mem.pelvis_cmd[c] = step_toward(mem.pelvis_cmd[c], goal, p[c, RP.PUSH_PELVIS_RATE] * speed * dt)
    lead = mem.pelvis_cmd[c] - P
    lead_max = p[c, RP.PUSH_PELVIS_LEAD]
    if wp.length(lead) > lead_max:
        mem.pelvis_cmd[c] = P + lead * (lead_max / wp.length(lead))
    rate = p[c, RP.PUSH_PITCH_RATE]
    mem.pitch_cmd[c] = mem.pitch_cmd[c] + wp.clamp(p[c, RP.PUSH_PITCH] - mem.pitch_cmd[c], -rate * dt, rate * dt)
    # on hands and knees once the arms have pushed the chest up, not only the hips (the hips rise faster than
    # the rate-limited arms straighten: measured, the tuck then started chest down)
    chest_raised = int(sh_z > p[c, RP.PUSH_CHEST_UP] * arm)
    if done == 1:
        if sh_z > mem.push_best[c] + p[c, RP.PUSH_RISE_STEP]:
            mem.push_best[c] = sh_z
            mem.push_stall[c] = 0.0
        else:
            mem.push_stall[c] = mem.push_stall[c] + dt
    # the push can get the shoulders no higher (short arms stop a few cm short of push_chest_up): tuck from here
    stalled = int(mem.push_stall[c] > p[c, RP.PUSH_CHEST_STALL] and sh_z > p[c, RP.PUSH_CHEST_STALL_UP] * arm)
    chest_up = int(chest_raised == 1 or stalled == 1 or clock > p[c, RP.PUSH_CHEST_TIMEOUT])
    if chest_raised == 0 and clock > p[c, RP.PUSH_GIVE_UP] and mem.push_from_roll[c] == 1:
        new_phase = RisePhase.SETTLING  # rest on the front and start again from there
        chest_up = 0
    if done == 1 and P[2] > p[c, RP.PUSH_TABLE_REACHED] * z_table and chest_up == 1 and clock > p[c, RP.PUSH_MIN_TIME]:
        sub = RisePhase.TUCK  # on hands and knees: tuck the feet under
        mem.tuck_clock[c] = 0.0
        mem.tuck_heading[c] = heading_of(wp.transform_get_rotation(body_q[base + CHEST]))
        # the hands hold where the palms are (the push brings the shoulders over them and the palms slip: kept,
        # the tuck's goals were ~0.5 m ahead and the arms reached for them, head first)
        mem.limb_target[c, 0] = horizontal(m.tip_l)
        mem.limb_target[c, 1] = horizontal(m.tip_r)
    return sub, new_phase, legs
