"""Paper phase 2: the point mass rises vertically toward full leg extension (secondary) while its horizontal
position is servoed so the CoM stays over the feet support region (primary).

The legs follow by IK from the commanded pelvis; the trunk straightens as the hips rise. Integral terms hold
the CoM over the soles: the PD-tracked legs sag, so a lead proportional to the error alone leaves a steady CoM
error (measured: 6-10 cm behind the soles, and a sideways drift to 17 cm that nothing corrected). The pelvis goal
is anchored in the world, not on the pelvis: a goal that rides along with the pelvis follows it when it drifts
(measured: 0.2-0.4 m sideways off the feet, hips and ankles at their limits).
"""

from __future__ import annotations

import warp as wp

from ..phases import RisePhase
from ..rise_params import RiseParam as RP
from .common import BODY_COUNT, COORD_COUNT, FOOT_L, clamp_length, heading_of, horizontal, sole_centre
from .indices import ARM_DOFS, Dof, LimbMode
from .limbs import plant_feet
from .measure import Measurement
from .rise import smoothstep
from .types import CharacterModel, RiseWork, vec31

wp.set_module_options({"enable_backward": False})

LIFT_SPAN_MIN = wp.constant(0.05)
"""Smallest rise the lift's progress is measured over [m] (a body spawned near the top)."""
STOOD_TILT = wp.constant(0.3)
"""Phase 2 hands over to standing with the chest within this of vertical [rad] ..."""
STOOD_PELVIS = wp.constant(0.85)
"""... and the pelvis above this fraction of its standing height."""


@wp.func
def lift_enter(c: int, mem: RiseWork, m: Measurement, body_q: wp.array[wp.transform], joint_q: wp.array[float]):
    """Entering phase 2 (or spawned into it, e.g. crouched): the model starts where the body is."""
    if wp.length(mem.heading[c]) < 0.5:
        mem.heading[c] = heading_of(m.pelvis_q)
    mem.pelvis_cmd[c] = m.pelvis
    mem.pitch_cmd[c] = m.pelvis_pitch
    mem.lift_pitch0[c] = mem.pitch_cmd[c]
    mem.lift_height0[c] = m.pelvis[2]
    q_spine = c * COORD_COUNT + 7
    mem.lift_spine[c] = wp.vec2(joint_q[q_spine + Dof.LUMBAR_FLEX], joint_q[q_spine + Dof.THORAX_FLEX])
    mem.lift_anchor[c] = wp.vec3(m.pelvis[0], m.pelvis[1], 0.0)
    mem.lift_lean[c] = 0.0
    mem.limb_mode[c, 0] = LimbMode.FREE
    mem.limb_mode[c, 1] = LimbMode.FREE
    plant_feet(c, c * BODY_COUNT, mem, body_q)


@wp.func
def lift_height(
    c: int, mdl: CharacterModel, mem: RiseWork, m: Measurement, err: wp.vec3, err_fwd: float, speed: float, dt: float
):
    """The pelvis goal's height this tick [m]: it rises while the CoM is over the feet, easing into the top."""
    p = mdl.params
    h = mem.heading[c]
    z_top = m.stand_height  # the legs end straight, as the standing pose has them (no snap when it takes over)
    z = mem.pelvis_cmd[c][2]
    # a CoM behind the soles but inside the feet may rise too: in a deep squat the ankles are at their stop, so
    # the pelvis can only come forward by rising (the knee stays put, the thigh swings up)
    sideways = wp.abs(wp.dot(err, wp.cross(wp.vec3(0.0, 0.0, 1.0), h)))
    behind = int(err_fwd < 0.0 and sideways < p[c, RP.LIFT_BEHIND_WIDTH])
    if m.support < p[c, RP.LIFT_SUPPORT] and (
        wp.length(err) < p[c, RP.LIFT_ERROR] or (behind == 1 and m.support < p[c, RP.LIFT_BEHIND_SUPPORT])
    ):
        ease = wp.clamp((z_top - z) / p[c, RP.LIFT_EASE], p[c, RP.LIFT_EASE_MIN], 1.0)
        z = wp.min(z_top, z + p[c, RP.LIFT_RATE] * speed * ease * dt)
    return wp.min(z, m.pelvis[2] + p[c, RP.LIFT_LEAD])  # do not run away from the body


@wp.func
def lift_step(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    joint_q: wp.array[float],
    com_mapping: int,
    speed: float,
    phase: int,
    phase_time: float,
    phase_time_in: float,
    dt: float,
    desired: vec31,
):
    """One tick of phase 2. Returns (new phase: LIFTING, RISEN, FALLING or SETTLING; desired)."""
    p = mdl.params
    new_phase = int(RisePhase.LIFTING)
    if wp.length(mem.heading[c]) < 0.5 or phase != RisePhase.LIFTING or phase_time_in == 0.0:
        lift_enter(c, mem, m, body_q, joint_q)
    h = mem.heading[c]
    P = m.pelvis
    feet = sole_centre(body_q, c * BODY_COUNT, h, mdl.body_shape_offset[c, FOOT_L][0])
    com_ref = m.com
    if com_mapping == 0:
        com_ref = P  # fast mapping: the hip midpoint stands in for the CoM
    err = horizontal(com_ref - feet)
    err_fwd = wp.dot(err, h)
    # integral terms (see the module docstring)
    a = mem.lift_anchor[c]
    anchor = wp.vec3(a[0], a[1], 0.0) - p[c, RP.LIFT_KI] * dt * err
    anchor = horizontal(P) + clamp_length(anchor - horizontal(P), p[c, RP.LIFT_BIAS_MAX])
    bias_lean = wp.clamp(
        mem.lift_lean[c] - p[c, RP.LIFT_KI_LEAN] * dt * err_fwd, p[c, RP.LIFT_LEAN_MIN], p[c, RP.LIFT_LEAN_MAX]
    )
    mem.lift_anchor[c] = wp.vec3(anchor[0], anchor[1], 0.0)
    mem.lift_lean[c] = bias_lean
    # primary: shift the pelvis against the CoM error (the pelvis carries most of the mass); the legs can move
    # the pelvis only so far, lean does the rest
    shift = -p[c, RP.LIFT_KP] * err - p[c, RP.LIFT_KD] * horizontal(m.com_vel)
    shift = clamp_length(shift, p[c, RP.LIFT_SHIFT_MAX])
    target_xy = anchor + shift
    z0 = mem.lift_height0[c]
    z_top = m.stand_height
    z = lift_height(c, mdl, mem, m, err, err_fwd, speed, dt)
    mem.pelvis_cmd[c] = wp.vec3(target_xy[0], target_xy[1], z)
    s_up = wp.clamp((z - z0) / wp.max(z_top - z0, LIFT_SPAN_MIN), 0.0, 1.0)
    # trunk: from its start lean to upright; leaning further forward brings a CoM that is behind forward
    lean_err = wp.clamp(-p[c, RP.LIFT_LEAN_GAIN] * err_fwd, p[c, RP.LIFT_LEAN_ERR_MIN], p[c, RP.LIFT_LEAN_ERR_MAX])
    lean = mem.lift_pitch0[c] * (1.0 - smoothstep(s_up)) + lean_err
    lean = lean + bias_lean * (1.0 - smoothstep(s_up))  # straight legs stand upright over the feet
    mem.pitch_cmd[c] = wp.clamp(lean, p[c, RP.LIFT_PITCH_MIN], p[c, RP.LIFT_PITCH_MAX])
    # a back rounded at the start (phase 1 reaches down to the hands) unrounds as the body rises
    unround = 1.0 - smoothstep(s_up)
    desired[Dof.LUMBAR_FLEX] = mem.lift_spine[c][0] * unround
    desired[Dof.THORAX_FLEX] = mem.lift_spine[c][1] * unround
    for i in range(2):
        k0 = Dof.SHOULDER_FLEX_L + ARM_DOFS * i
        desired[k0 + 0] = p[c, RP.LIFT_ARM_FORWARD] * (1.0 - s_up)  # a counterweight, at the sides at the end
        desired[k0 + 3] = p[c, RP.LIFT_ELBOW]
    if (
        s_up >= p[c, RP.LIFT_DONE]
        and P[2] > STOOD_PELVIS * m.stand_height
        and m.tilt < STOOD_TILT
        and m.support < p[c, RP.LIFT_DONE_SUPPORT]
    ):
        new_phase = RisePhase.RISEN  # the standing pose finishes the extension at the bounded target rate
        mem.risen[c] = 1
        mem.stood_timer[c] = 0.0
    elif m.support_all > p[c, RP.LIFT_FALL_SUPPORT] and wp.length(m.com_vel) > p[c, RP.LIFT_FALL_SPEED]:
        new_phase = RisePhase.FALLING
    elif phase_time > p[c, RP.LIFT_TIMEOUT]:
        new_phase = RisePhase.SETTLING
    return new_phase, desired
