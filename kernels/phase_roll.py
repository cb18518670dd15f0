"""Paper phase 0, first part: the roll of a supine or side-lying body onto its front, and its braced landing.

The roll's progress (``RiseWork.roll_progress``) is a coordinate: 0 bridging off the leading foot, 1 the leading
arm reaches across the body, 2 the leading leg swings across; from ROLL_LANDED on, the body has landed face
down and the value counts the seconds braced on from there.

Landing: the body falls from its side onto its front at ~5 rad/s. With the push-up's arms swinging to their
goals nothing stopped it, and it rolled on over the leading side onto its back (isolated supine bodies: 26 of
31 turned 50-280 deg past face down). Braced (leading palm beside the chest, elbow up and back; the lower arm
overhead; legs apart), 29 of 32 stay on the front.
"""

from __future__ import annotations

import warp as wp

from ..phases import RisePhase
from ..rise_params import RiseParam as RP
from .indices import ARM_DOFS, LEG_DOFS, Dof
from .measure import Measurement
from .phases import in_phase0
from .types import CharacterModel, RiseWork, vec31

wp.set_module_options({"enable_backward": False})

ROLL_LANDED = wp.constant(3.0)
"""``roll_progress`` once face down; it counts up from here while braced."""
ROLL_ARM_ACROSS = wp.constant(1.0)
"""``roll_progress``: the leading arm reaches across the body."""
ROLL_LEG_ACROSS = wp.constant(2.0)
"""``roll_progress``: the leading leg swings across."""


@wp.func
def roll_enter_and_land(
    c: int, mdl: CharacterModel, mem: RiseWork, m: Measurement, phase: int, new_phase: int, dt: float
):
    """Phase 0's entry and the roll's landing: the sub-phase this tick runs, the new phase (SETTLING if the
    landing rolled off the front) and whether the body is still braced (1) or may start its push-up (0)."""
    p = mdl.params
    sub = new_phase
    if in_phase0(phase) == 0:
        sub = RisePhase.ROLLING
        mem.roll_progress[c] = 0.0  # roll_top was chosen on leaving RESTING
        mem.risen[c] = 0
    prone = p[c, RP.PRONE_BELLY]
    if sub == RisePhase.ROLLING and in_phase0(phase) == 1 and m.belly[2] < prone and mem.roll_progress[c] < ROLL_LANDED:
        mem.roll_progress[c] = ROLL_LANDED  # rolled onto the front: brace and come to rest before the push-up
        sub = RisePhase.ROLL_LANDING
    landing = int(sub == RisePhase.ROLL_LANDING)
    if landing == 1:
        progress = mem.roll_progress[c] + dt
        mem.roll_progress[c] = progress
        if m.belly[2] > p[c, RP.ROLL_OFF_BELLY]:
            new_phase = RisePhase.SETTLING  # rolled off the front again
        calm = int(
            m.max_ang < p[c, RP.ROLL_CALM_ANGULAR]
            and m.belly[2] < p[c, RP.ROLL_CALM_BELLY]
            and progress > ROLL_LANDED + p[c, RP.ROLL_LAND_MIN]
        )
        if calm == 1 or progress > ROLL_LANDED + p[c, RP.ROLL_LAND_MAX]:
            landing = 0
    return sub, new_phase, landing


@wp.func
def brace_targets(c: int, mdl: CharacterModel, mem: RiseWork, desired: vec31):
    """Landed on the front: braced against rolling on over (the side that led the roll props it)."""
    p = mdl.params
    for i in range(2):
        k0 = Dof.SHOULDER_FLEX_L + ARM_DOFS * i
        if i == mem.roll_top[c]:  # the side that led the roll: roll_top 0 is the left
            desired[k0 + 0] = p[c, RP.BRACE_LEAD_SHOULDER]
            desired[k0 + 1] = p[c, RP.BRACE_LEAD_ABDUCT]
            desired[k0 + 3] = p[c, RP.BRACE_LEAD_ELBOW]
        else:
            desired[k0 + 0] = p[c, RP.BRACE_LOW_SHOULDER]
            desired[k0 + 1] = p[c, RP.BRACE_LOW_ABDUCT]
            desired[k0 + 3] = p[c, RP.BRACE_LOW_ELBOW]
        desired[Dof.HIP_FLEX_L + LEG_DOFS * i + 1] = p[c, RP.BRACE_HIP_ABDUCT]
        desired[Dof.HIP_FLEX_L + LEG_DOFS * i + 3] = p[c, RP.BRACE_KNEE]
    return desired


@wp.func
def roll_step(c: int, mdl: CharacterModel, mem: RiseWork, m: Measurement, attempt_time: float, desired: vec31):
    """The roll over the front, led by the upper side's arm and leg (paper phase 0).

    The leading leg plants its foot and bridges, its hand pressed into the ground, while the spine twists
    toward the far side: the leading side lifts. Then the leading arm reaches across the body, and once on the
    side the leading leg swings across too, and the body falls onto its front.
    """
    p = mdl.params
    s = 1.0
    hip = int(Dof.HIP_FLEX_L)
    sh = int(Dof.SHOULDER_FLEX_L)
    sh_low = int(Dof.SHOULDER_FLEX_R)
    if mem.roll_top[c] == 1:
        s = -1.0
        hip = int(Dof.HIP_FLEX_R)
        sh = int(Dof.SHOULDER_FLEX_R)
        sh_low = int(Dof.SHOULDER_FLEX_L)
    rolled = m.side_axis[2] * s  # > 0 once the leading side is up [1]
    if attempt_time < p[c, RP.ROLL_PREP]:
        desired[hip + 0] = p[c, RP.ROLL_PREP_HIP]
        desired[hip + 3] = p[c, RP.ROLL_PREP_KNEE]
        desired[hip + 4] = p[c, RP.ROLL_PREP_ANKLE]
    else:
        if rolled > p[c, RP.ROLL_CROSS]:
            mem.roll_progress[c] = wp.max(mem.roll_progress[c], ROLL_ARM_ACROSS)
        if rolled > p[c, RP.ROLL_OVER]:
            mem.roll_progress[c] = ROLL_LEG_ACROSS
        progress = mem.roll_progress[c]
        if progress < 0.5 * (ROLL_ARM_ACROSS + ROLL_LEG_ACROSS):
            desired[hip + 0] = p[c, RP.ROLL_BRIDGE_HIP]
            desired[hip + 1] = p[c, RP.ROLL_BRIDGE_ABDUCT]
            desired[hip + 2] = p[c, RP.ROLL_BRIDGE_ROTATE]
            desired[hip + 3] = p[c, RP.ROLL_BRIDGE_KNEE]
            desired[hip + 4] = p[c, RP.ROLL_BRIDGE_ANKLE]
        else:
            # nearly straight (a bent knee would land in front and prop the body on its side)
            desired[hip + 0] = p[c, RP.ROLL_ACROSS_HIP]
            desired[hip + 1] = p[c, RP.ROLL_ACROSS_ABDUCT]
            desired[hip + 3] = p[c, RP.ROLL_ACROSS_KNEE]
        if progress < 0.5 * ROLL_ARM_ACROSS:
            desired[sh + 0] = p[c, RP.ROLL_PRESS_SHOULDER]
            desired[sh + 1] = p[c, RP.ROLL_PRESS_ABDUCT]
        else:
            desired[sh + 0] = p[c, RP.ROLL_REACH_SHOULDER]
            desired[sh + 1] = p[c, RP.ROLL_REACH_ABDUCT]
    desired[sh_low + 0] = p[c, RP.ROLL_LOW_SHOULDER]  # the lower arm overhead, out of the way of the roll
    # the twist decides the direction of the roll (reversed, the body rolls onto the leading side)
    desired[Dof.LUMBAR_TWIST] = p[c, RP.ROLL_LUMBAR_TWIST] * s
    desired[Dof.THORAX_TWIST] = p[c, RP.ROLL_THORAX_TWIST] * s
    desired[Dof.NECK_TWIST] = p[c, RP.ROLL_NECK_TWIST] * s
    desired[Dof.LUMBAR_FLEX] = p[c, RP.ROLL_LUMBAR_FLEX]
    return desired
