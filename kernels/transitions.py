"""Generic transitions of the state machine: quarantine, fall, settle, rest, caught itself, start of a rise.

The rise's own transitions (between its sub-phases, and back to SETTLING when an attempt fails) live in the
phase modules.
"""

from __future__ import annotations

import warp as wp

from ..phases import RisePhase
from ..rise_params import RiseParam as RP
from .common import BODY_COUNT, PELVIS, horizontal
from .indices import Metric
from .measure import Measurement
from .phases import on_feet
from .types import CharacterModel, ControllerConfig, RiseWork

wp.set_module_options({"enable_backward": False})

FALL_SETTLE_MIN = wp.constant(0.3)
"""A fall lasts at least this long [s] ..."""
FALL_SETTLE_SPEED = wp.constant(1.0)
"""... and ends once every body is slower than this [m/s] ..."""
FALL_SETTLE_MAX = wp.constant(3.0)
"""... or after this long [s]."""
UPRIGHT_PELVIS = wp.constant(0.85)
"""Upright: pelvis above this fraction of its standing height ..."""
UPRIGHT_TILT = wp.constant(0.3)
"""... chest within this of vertical [rad] (and the CoM over the feet)."""
REST_DISTURBED = wp.constant(3.0)
"""A resting body moving faster than this times the rest speed is settling again [1]."""
ROLL_CHECK_TICKS = wp.constant(30)
"""The crowd-aware roll's neighbour scan runs on every this-many-th tick: it reads every character's pelvis
(O(N) per resting body, ~0.1 ms of latency per tick on an H100 at N = 1,000), so on the other ticks no thread
of the launch scans; a resting body waits at most 50 ms longer at 600 Hz."""


@wp.func
def roll_clearance(
    body_q: wp.array[wp.transform], phase: wp.array[wp.int32], c: int, P: wp.vec3, away: wp.vec3, clear_max: float
):
    """Horizontal distance to the nearest pelvis of someone on their feet or lifting on the ``away`` side of
    ``P`` [m], capped at ``clear_max``: the room a roll toward ``away`` has before its limbs reach them."""
    clear = float(clear_max)
    for k in range(phase.shape[0]):
        if k != c and (on_feet(phase[k]) == 1 or phase[k] == RisePhase.LIFTING):
            rel = horizontal(wp.transform_get_translation(body_q[k * BODY_COUNT + PELVIS]) - P)
            if wp.dot(rel, away) > 0.0:
                clear = wp.min(clear, wp.length(rel))
    return clear


@wp.func
def roll_side(
    c: int,
    t: float,
    cfg: ControllerConfig,
    mdl: CharacterModel,
    m: Measurement,
    body_q: wp.array[wp.transform],
    phase_in: wp.array[wp.int32],
    attempts: float,
):
    """Which side leads the roll (0 left, 1 right) and whether the roll may start (1) now.

    The upper side leads, so a body on its side rolls straight onto its front. In a shared world (prone
    bodies do not roll) the roll led by side s = ±1 turns the body about its long axis and travels toward -s:
    both directions are checked for people on their feet, a free one preferred, else the body rests until
    one clears. It never rolls toward someone standing (a timed fallback that did knocked them over). With
    ``retry_flip_roll``, every second attempt starts from the other side (a retry that differs).
    """
    roll_top = int(m.side_axis[2] < 0.0)
    if mdl.params[c, RP.RETRY_FLIP_ROLL] > 0.5 and int(attempts) % 2 == 1:
        roll_top = 1 - roll_top
    go = int(1)
    prone = mdl.params[c, RP.PRONE_BELLY]
    clear_max = mdl.params[c, RP.ROLL_CLEAR]
    if cfg.crowd_aware != 0 and m.belly[2] >= prone and int(t / cfg.dt + 0.5) % ROLL_CHECK_TICKS != 0:
        go = 0
    elif cfg.crowd_aware != 0 and m.belly[2] >= prone:
        across = horizontal(wp.cross(m.long_axis, wp.vec3(0.0, 0.0, 1.0)))
        across = across / wp.max(wp.length(across), 1.0e-6)
        s_top = 1.0 - 2.0 * float(roll_top)
        clear_top = roll_clearance(body_q, phase_in, c, m.pelvis, across * (-s_top), clear_max)
        clear_flip = float(0.0)  # a body on its side cannot lead with its lower side
        if wp.abs(m.side_axis[2]) < mdl.params[c, RP.ROLL_FLIP_MAX]:
            clear_flip = roll_clearance(body_q, phase_in, c, m.pelvis, across * s_top, clear_max)
        if clear_top < clear_max and clear_flip >= clear_max:
            roll_top = 1 - roll_top
        elif clear_top < clear_max:
            go = 0
    return roll_top, go


@wp.func
def generic_transitions(
    c: int,
    t: float,
    cfg: ControllerConfig,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    phase: int,
    phase_time: float,
    rest_timer_in: float,
    body_q: wp.array[wp.transform],
    phase_in: wp.array[wp.int32],
    metrics_in: wp.array2d[float],
    metrics_out: wp.array2d[float],
):
    """Advances the phase by the transitions every character has. Returns (new phase, rest timer [s])."""
    rest_timer = rest_timer_in
    new_phase = phase
    attempts = metrics_in[c, Metric.ATTEMPTS]
    P = m.pelvis
    upright_h = UPRIGHT_PELVIS * m.stand_height
    if phase != RisePhase.QUARANTINED and (m.finite == 0 or m.max_lin > cfg.unstable_speed):
        new_phase = RisePhase.QUARANTINED
        metrics_out[c, Metric.TIME_QUARANTINED] = t
    elif on_feet(phase) == 1:
        # a hop (no sole corner on the ground) is not a fall; a tilt or the CoM past the feet is
        # (the CoM is judged against the stance: sole corners up to ROCK_HEIGHT, so a heel rock-back is no fall)
        if m.tilt > cfg.fall_tilt or (m.foot_points > 0 and m.stance_support > cfg.fall_com_margin):
            new_phase = RisePhase.FALLING
            if metrics_in[c, Metric.TIME_FALLEN] < 0.0:
                metrics_out[c, Metric.TIME_FALLEN] = t
        elif phase == RisePhase.RISEN and phase_time >= mdl.params[c, RP.SUPPORT_FADE]:
            new_phase = RisePhase.STANDING  # the rise's weight support has faded out
    elif phase == RisePhase.FALLING:
        if phase_time > FALL_SETTLE_MIN and (m.max_lin < FALL_SETTLE_SPEED or phase_time > FALL_SETTLE_MAX):
            new_phase = RisePhase.SETTLING
    elif phase == RisePhase.SETTLING or phase == RisePhase.RESTING:
        if m.max_lin < cfg.rest_linear_speed and m.max_ang < cfg.rest_angular_speed:
            rest_timer += cfg.dt
        else:
            rest_timer = 0.0
        if (
            phase == RisePhase.SETTLING
            and rest_timer >= cfg.rest_window
            and not (P[2] > upright_h and m.tilt < UPRIGHT_TILT)
        ):
            new_phase = RisePhase.RESTING
            if metrics_in[c, Metric.TIME_RESTED] < 0.0:
                metrics_out[c, Metric.TIME_RESTED] = t
        if P[2] > upright_h and m.tilt < UPRIGHT_TILT and m.support < 0.0:
            # caught itself (or was never down): the standing controller takes over; after a rise whose support
            # has not faded (a stumble right after standing up) it fades from here
            new_phase = RisePhase.STANDING
            if mem.risen[c] == 1:
                new_phase = RisePhase.RISEN
            mem.stood_timer[c] = 0.0
        elif phase == RisePhase.RESTING:
            if rest_timer == 0.0 and m.max_lin > REST_DISTURBED * cfg.rest_linear_speed:
                new_phase = RisePhase.SETTLING
            elif cfg.rise_enabled != 0 and phase_time >= mdl.params[c, RP.RETRY_BACKOFF] * attempts:
                roll_top, go = roll_side(c, t, cfg, mdl, m, body_q, phase_in, attempts)
                if go == 1:
                    new_phase = RisePhase.ROLLING
                    mem.roll_top[c] = roll_top
                    metrics_out[c, Metric.ATTEMPTS] = metrics_in[c, Metric.ATTEMPTS] + 1.0
    if phase == RisePhase.QUARANTINED:
        new_phase = RisePhase.QUARANTINED
    return new_phase, rest_timer
