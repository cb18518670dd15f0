"""Paper phase 1: the low-dimensional model's point mass moves toward the feet support region.

Eq. 1, phase 1: the limbs stay within [min, max] length (primary), the point mass goes over the feet (secondary),
solved with a fixed number of projection iterations, primary constraints projected last. Whenever the model can
get no closer, the hand farther from the feet swings on a Bézier curve to the side of the body at the point mass
while the other hand supports. Once the CoM is over the feet, phase 2 takes over.
"""

from __future__ import annotations

import warp as wp

from ..phases import RisePhase
from ..rise_params import RiseParam as RP
from .common import BODY_COUNT, heading_of, horizontal, step_toward
from .indices import Dof, Limb, LimbMode, Style
from .limbs import advance_swing, plant_feet, start_swing
from .measure import Measurement, palm_tip
from .rise import project_shell
from .types import CharacterModel, RiseWork, vec31

wp.set_module_options({"enable_backward": False})

MODEL_ITERATIONS = wp.constant(10)
"""Projection iterations of the low-dimensional model per tick."""


@wp.func
def crawl_enter(c: int, mem: RiseWork, m: Measurement, body_q: wp.array[wp.transform]):
    """Starts phase 1 from the body as it is: the model at the pelvis, the feet planted where they are."""
    mem.crawl_best[c] = 1.0e6
    mem.crawl_stall[c] = 0.0
    mem.pelvis_cmd[c] = m.pelvis
    mem.pitch_cmd[c] = m.pelvis_pitch
    plant_feet(c, c * BODY_COUNT, mem, body_q)


@wp.func
def crawl_spawned(c: int, mem: RiseWork, m: Measurement, body_q: wp.array[wp.transform]):
    """A character spawned into phase 1: hands and feet are planted where they are."""
    mem.heading[c] = heading_of(m.pelvis_q)
    mem.pelvis_cmd[c] = m.pelvis
    mem.pitch_cmd[c] = m.pelvis_pitch
    mem.crawl_best[c] = 1.0e6
    mem.crawl_stall[c] = 0.0
    mem.limb_target[c, 0] = horizontal(m.tip_l)
    mem.limb_target[c, 1] = horizontal(m.tip_r)
    mem.limb_mode[c, 0] = LimbMode.PLANTED
    mem.limb_mode[c, 1] = LimbMode.PLANTED
    plant_feet(c, c * BODY_COUNT, mem, body_q)


@wp.func
def crawl_model(c: int, mdl: CharacterModel, mem: RiseWork, m: Measurement, feet: wp.vec3):
    """Solves the low-dimensional model: the point mass (pelvis goal) that carries the CoM over the feet
    within the telescopic limbs' ranges [m]."""
    p = mdl.params
    h = mem.heading[c]
    ankle_h = mdl.limb_length[c, Limb.ANKLE_HEIGHT]
    leg = mdl.limb_length[c, Limb.THIGH] + mdl.limb_length[c, Limb.SHIN]
    shoulder_dz = mdl.limb_length[c, Limb.SHOULDER_Z] - m.stand_height
    arm = mdl.limb_length[c, Limb.UPPER_ARM] + m.reach
    arm_max = (shoulder_dz + arm * p[c, RP.CRAWL_ARM_MAX]) * mdl.style[c, Style.ARM_EXTENSION]
    arm_min = p[c, RP.CRAWL_ARM_MIN] * arm_max
    leg_max = (leg * p[c, RP.CRAWL_LEG_MAX]) * mdl.style[c, Style.LEG_EXTENSION]
    leg_min = p[c, RP.CRAWL_LEG_MIN] * leg
    # sit back over the feet (heels) rather than piking: the legs are strong, the arms are not
    z_pref = ankle_h + p[c, RP.CRAWL_HEIGHT] * leg * mdl.style[c, Style.COM_HEIGHT]
    # the point mass is the CoM: the pelvis goal carries the CoM over the feet (its offset from the pelvis
    # kept); the model's limb constraints are on the pelvis
    to_feet = horizontal(feet - m.com)
    goal = wp.vec3(m.pelvis[0] + to_feet[0], m.pelvis[1] + to_feet[1], z_pref)
    cm = mem.pelvis_cmd[c]
    # keep the point mass on the line between the hands and the feet (no sideways drift)
    lat_axis = wp.cross(wp.vec3(0.0, 0.0, 1.0), h)
    mid = 0.5 * (feet + 0.5 * (mem.limb_target[c, 0] + mem.limb_target[c, 1]))
    goal = goal + lat_axis * (wp.dot(mid - goal, lat_axis))
    relax = p[c, RP.CRAWL_RELAX]
    floor = ankle_h + p[c, RP.CRAWL_MIN_HEIGHT]
    for _it in range(MODEL_ITERATIONS):
        cm = cm + relax * (goal - cm)
        for i in range(2):
            if mem.limb_mode[c, i] == LimbMode.PLANTED:
                cm = project_shell(cm, mem.limb_target[c, i], arm_min, arm_max)
        for i in range(2):
            cm = project_shell(cm, mem.limb_target[c, 2 + i], leg_min, leg_max)
        cm = wp.vec3(cm[0], cm[1], wp.max(cm[2], floor))
    return cm, to_feet


@wp.func
def crawl_swap_hands(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    feet: wp.vec3,
    cmd: wp.vec3,
    d_c: float,
    settled: float,
    speed: float,
    dt: float,
):
    """ "When it can get no closer": swing the hand farther from the feet to the side of the body at the point
    mass; the other hand is the support meanwhile. Advances a swing in progress."""
    p = mdl.params
    h = mem.heading[c]
    swinging = int(-1)
    for i in range(2):
        if mem.limb_mode[c, i] == LimbMode.SWING:
            swinging = i
    if (
        swinging < 0
        and mem.crawl_stall[c] > p[c, RP.CRAWL_STALL]
        and settled < p[c, RP.CRAWL_SETTLED]
        and d_c > p[c, RP.CRAWL_NEAR]
    ):
        far = int(0)
        if wp.dot(mem.limb_target[c, 1] - feet, h) > wp.dot(mem.limb_target[c, 0] - feet, h):
            far = 1
        sgn = 1.0 - 2.0 * float(far)
        lat = wp.cross(wp.vec3(0.0, 0.0, 1.0), h)
        ahead = wp.max(
            p[c, RP.CRAWL_HAND_AHEAD], p[c, RP.CRAWL_HAND_AHEAD_RATIO] * wp.dot(mem.limb_target[c, far] - cmd, h)
        )
        out = sgn * (mdl.limb_length[c, Limb.SHOULDER_Y] + p[c, RP.CRAWL_HAND_OUT])
        goal_hand = horizontal(cmd) + h * ahead + lat * out
        start_swing(c, far, mem, palm_tip(m, far), goal_hand)
        mem.crawl_stall[c] = 0.0
        mem.crawl_best[c] = 1.0e6
    if swinging >= 0:
        advance_swing(c, swinging, mdl, mem, speed, p[c, RP.CRAWL_SWING], dt)


@wp.func
def crawl_step(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    speed: float,
    phase_time: float,
    on_side: int,
    new_phase: int,
    dt: float,
    desired: vec31,
):
    """One tick of phase 1. Returns (new phase: CRAWLING, LIFTING or SETTLING; desired)."""
    p = mdl.params
    if wp.length(mem.heading[c]) < 0.5:
        crawl_spawned(c, mem, m, body_q)
    h = mem.heading[c]
    foot = mdl.limb_length[c, Limb.FOOT]
    feet = 0.5 * (mem.limb_target[c, 2] + mem.limb_target[c, 3]) + h * (p[c, RP.CRAWL_FEET_AHEAD] * foot)
    cm, to_feet = crawl_model(c, mdl, mem, m, feet)
    cmd = step_toward(mem.pelvis_cmd[c], cm, speed * dt)
    lead = cmd - m.pelvis
    lead_max = p[c, RP.CRAWL_PELVIS_LEAD]
    if wp.length(lead) > lead_max:
        cmd = m.pelvis + lead * (lead_max / wp.length(lead))
    mem.pelvis_cmd[c] = cmd
    # trunk pitched so the shoulders sit above the hands
    arm = mdl.limb_length[c, Limb.UPPER_ARM] + m.reach
    hands = 0.5 * (mem.limb_target[c, 0] + mem.limb_target[c, 1])
    shoulder_goal = hands + wp.vec3(0.0, 0.0, p[c, RP.CRAWL_SHOULDER_UP] * arm)
    to_shoulder = shoulder_goal - cmd
    pitch_goal = wp.clamp(
        wp.atan2(wp.dot(to_shoulder, h), to_shoulder[2]), p[c, RP.CRAWL_PITCH_MIN], p[c, RP.CRAWL_PITCH_MAX]
    )
    rate = p[c, RP.CRAWL_PITCH_RATE]
    mem.pitch_cmd[c] = mem.pitch_cmd[c] + wp.clamp(pitch_goal - mem.pitch_cmd[c], -rate * dt, rate * dt)
    # a rounded back brings the shoulders down toward the hands
    desired[Dof.LUMBAR_FLEX] = p[c, RP.CRAWL_LUMBAR]
    desired[Dof.THORAX_FLEX] = p[c, RP.CRAWL_THORAX]
    # progress and support-hand swaps
    d_c = wp.max(m.support, 0.0) + p[c, RP.CRAWL_DISTANCE_WEIGHT] * wp.length(to_feet)
    if d_c < mem.crawl_best[c] - p[c, RP.CRAWL_PROGRESS]:
        mem.crawl_best[c] = d_c
        mem.crawl_stall[c] = 0.0
    else:
        mem.crawl_stall[c] = mem.crawl_stall[c] + dt
    crawl_swap_hands(c, mdl, mem, m, feet, cmd, d_c, wp.length(cm - cmd), speed, dt)
    # CoM over the feet support region: phase 2 (inside by a margin while a palm is down and may carry weight;
    # with both palms off the ground anywhere inside: nothing else holds the body, and phase 1's low pelvis goal
    # folded a body spawned reaching for the ground, its CoM just inside its toes, over onto its back)
    palms_down = int(m.all_points > m.foot_points)
    ankle_h = mdl.limb_length[c, Limb.ANKLE_HEIGHT]
    if (m.support < p[c, RP.CRAWL_LIFT_SUPPORT] or (palms_down == 0 and m.support < 0.0)) and wp.length(m.com_vel) < p[
        c, RP.CRAWL_LIFT_SPEED
    ]:
        new_phase = RisePhase.LIFTING
        mem.limb_mode[c, 0] = LimbMode.FREE
        mem.limb_mode[c, 1] = LimbMode.FREE
    elif (
        phase_time > p[c, RP.CRAWL_TIMEOUT]
        or (m.pelvis[2] < ankle_h + p[c, RP.CRAWL_LOW_PELVIS] and phase_time > p[c, RP.CRAWL_LOW_TIME])
        or m.belly[2] > p[c, RP.CRAWL_BELLY_UP]
        or on_side == 1
    ):
        # no progress, collapsed, or rolled off the front: fall back and try again
        new_phase = RisePhase.SETTLING
    return new_phase, desired
