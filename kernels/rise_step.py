"""The rise controller's tick: dispatch to the phase modules, knock-over detection, the model → joint-target
mapping and the style layer. Each phase module returns its joint targets; this module composes them."""

from __future__ import annotations

import warp as wp

from ..phases import RisePhase
from ..rise_params import RiseParam as RP
from .indices import Dof, Style
from .mapping import LEGS_IK, map_model
from .measure import Measurement
from .phase_crawl import crawl_step
from .phase_lift import lift_step
from .phase_push_up import push_up_start, push_up_step
from .phase_roll import ROLL_LANDED, brace_targets, roll_enter_and_land, roll_step
from .phase_tuck import tuck_step
from .phases import in_phase0, in_rise, same_stage
from .types import CharacterModel, ControllerConfig, RiseWork, vec31

wp.set_module_options({"enable_backward": False})

@wp.func
def phase0_step(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    phase: int,
    new_phase: int,
    attempt_time: float,
    speed: float,
    on_side: int,
    dt: float,
    desired: vec31,
):
    """Paper phase 0: roll, landing, push-up and tuck, in that order; a tick may pass from one to the next
    (a prone body starts its push-up on its first tick). Returns (new phase, desired, use_ik, legs, push_arms)."""
    p = mdl.params
    sub, new_phase, landing = roll_enter_and_land(c, mdl, mem, m, phase, new_phase, dt)
    rolling = int(sub == RisePhase.ROLLING or sub == RisePhase.ROLL_LANDING)
    if in_phase0(new_phase) == 1 and rolling == 1 and landing == 0 and m.belly[2] < p[c, RP.PRONE_BELLY]:
        push_up_start(c, mdl, mem, m, phase, body_q)
        sub = RisePhase.PUSH_UP
        rolling = 0
    legs = LEGS_IK
    use_ik = int(0)
    push_arms = int(0)
    if landing == 1:
        desired = brace_targets(c, mdl, mem, desired)
    elif rolling == 1:
        desired = roll_step(c, mdl, mem, m, attempt_time, desired)
    elif sub == RisePhase.TUCK:
        new_phase, desired = tuck_step(c, mdl, mem, m, body_q, speed, attempt_time, on_side, new_phase, dt, desired)
    else:
        use_ik = 1
        push_arms = 1  # planted arms straighten under the shoulders instead of tracking the model
        sub, new_phase, legs = push_up_step(c, mdl, mem, m, body_q, speed, new_phase, dt)
    # the roll (with its landing) and the push-up each have roll_timeout (the push-up on its own clock)
    timeout = p[c, RP.ROLL_TIMEOUT]
    if in_phase0(new_phase) == 1 and (
        (rolling == 1 and attempt_time > timeout) or (sub == RisePhase.PUSH_UP and mem.push_clock[c] > timeout)
    ):
        new_phase = RisePhase.SETTLING
    if sub == RisePhase.ROLL_LANDING and mem.roll_progress[c] < ROLL_LANDED:
        sub = RisePhase.ROLLING  # a landing that did not calm down rolls on (its leg swung across again)
    if in_phase0(new_phase) == 1:
        new_phase = sub
    return new_phase, desired, use_ik, legs, push_arms


@wp.func
def rise_step(
    c: int,
    t: float,
    cfg: ControllerConfig,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    joint_q: wp.array[float],
    phase: int,
    new_phase: int,
    phase_time: float,
    phase_time_in: float,
    attempt_time: float,
):
    """One tick of the rise controller for a character whose phase after the generic transitions is
    ``new_phase``. Returns (new phase, joint targets [rad], shape (31,))."""
    p = mdl.params
    dt = cfg.dt
    desired = vec31()
    speed = mdl.style[c, Style.RISE_SPEED] * (1.0 - p[c, RP.TIRED_SLOWDOWN] * mdl.style[c, Style.TIRED])
    # collapsed onto its side (pelvis rolled past ~45° and low): no rise pose has that, so the attempt is over
    # (the height tests alone miss it: a pelvis on its side sits a half-width, ~0.15-0.25 m, above the ground)
    on_side = int(
        wp.abs(m.side_axis[2]) > p[c, RP.ON_SIDE_TILT] and m.pelvis[2] < p[c, RP.ON_SIDE_HEIGHT] * m.stand_height
    )
    legs = LEGS_IK
    use_ik = int(0)
    push_arms = int(0)
    if in_phase0(new_phase) == 1:
        new_phase, desired, use_ik, legs, push_arms = phase0_step(
            c, mdl, mem, m, body_q, phase, new_phase, attempt_time, speed, on_side, dt, desired
        )
    elif new_phase == RisePhase.CRAWLING:
        use_ik = 1
        new_phase, desired = crawl_step(c, mdl, mem, m, body_q, speed, phase_time, on_side, new_phase, dt, desired)
    elif new_phase == RisePhase.LIFTING:
        use_ik = 1
        new_phase, desired = lift_step(
            c, mdl, mem, m, body_q, joint_q, cfg.com_mapping, speed, phase, phase_time, phase_time_in, dt, desired
        )
    knock = p[c, RP.KNOCK_SPEED]
    if new_phase == RisePhase.ROLLING or new_phase == RisePhase.ROLL_LANDING or new_phase == RisePhase.PUSH_UP:
        knock = p[c, RP.KNOCK_SPEED_ROLL_FACTOR] * knock  # the roll drops the body onto its front on purpose
    if (
        (in_phase0(new_phase) == 1 or new_phase == RisePhase.CRAWLING)
        and same_stage(phase, new_phase) == 1
        and wp.length(m.com_vel) > knock
    ):
        new_phase = RisePhase.FALLING  # knocked over mid-rise (a push, a blast, another body): settle and retry
    if use_ik == 1 and in_rise(new_phase) == 1:
        desired = map_model(c, mdl, mem, m, body_q, joint_q, new_phase, legs, push_arms, desired)
    if in_rise(new_phase) == 1:
        # style layer (§5.1): secondary sway and looking around on the trunk and head only, so the limbs'
        # primary balance constraints are untouched
        phase_c = mdl.style_phase[c]  # drawn per character: its motion does not depend on its index
        sway = mdl.style[c, Style.SWAY] * wp.sin(p[c, RP.SWAY_FREQUENCY] * t + phase_c)
        look = mdl.style[c, Style.LOOK_AROUND] * wp.sin(p[c, RP.LOOK_FREQUENCY] * t + 2.0 * phase_c)
        desired[Dof.LUMBAR_BEND] = desired[Dof.LUMBAR_BEND] + sway
        desired[Dof.NECK_TWIST] = desired[Dof.NECK_TWIST] + look
    return new_phase, desired
