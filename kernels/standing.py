"""Standing: the balance controller (ankle strategy) and the "stood up" hold that ends a successful rise."""

from __future__ import annotations

import warp as wp

from ..rise_params import RiseParam as RP
from .common import BODY_COUNT, FOOT_L, heading_of, sole_centre
from .indices import LEG_DOFS, Dof, Metric
from .measure import Measurement
from .types import CharacterModel, ControllerConfig, RiseWork, vec31

wp.set_module_options({"enable_backward": False})

STOOD_PELVIS = wp.constant(0.9)
"""Stood up: pelvis at least this fraction of its standing height ..."""
STOOD_TILT = wp.constant(0.2618)
"""... torso within this of vertical [rad] (15°), the CoM over the feet ..."""
STOOD_HOLD = wp.constant(2.0)
"""... held this long [s]. The success criterion of the rise: fixed, not a tunable."""


@wp.func
def standing_step(
    c: int,
    t: float,
    cfg: ControllerConfig,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    metrics_in: wp.array2d[float],
    metrics_out: wp.array2d[float],
    desired: vec31,
):
    """Standing balance: tilts the body back over the feet centre; times the stood-up hold."""
    p = mdl.params
    fwd_s = heading_of(m.pelvis_q)
    left = wp.vec3(-fwd_s[1], fwd_s[0], 0.0)
    e = m.com - sole_centre(body_q, c * BODY_COUNT, fwd_s, mdl.body_shape_offset[c, FOOT_L][0])
    ex = wp.dot(e, fwd_s)
    ey = wp.dot(e, left)
    vx = wp.dot(m.com_vel, fwd_s)
    vy = wp.dot(m.com_vel, left)
    pitch_max = p[c, RP.BALANCE_PITCH_MAX]
    roll_max = p[c, RP.BALANCE_ROLL_MAX]
    pitch_b = wp.clamp(-(cfg.balance_gain * ex + cfg.balance_damping * vx), -pitch_max, pitch_max)
    roll_b = wp.clamp(-(cfg.balance_gain * ey + cfg.balance_damping * vy), -roll_max, roll_max)
    # soft knees: a knee locked at its limit turns every extension into a jolt (the body hops)
    for i in range(2):
        desired[Dof.HIP_FLEX_L + LEG_DOFS * i] = p[c, RP.STAND_HIP]
        desired[Dof.HIP_FLEX_L + LEG_DOFS * i + 3] = p[c, RP.STAND_KNEE]
    desired[Dof.ANKLE_FLEX_L] = p[c, RP.STAND_ANKLE] + pitch_b
    desired[Dof.ANKLE_FLEX_R] = p[c, RP.STAND_ANKLE] + pitch_b
    desired[Dof.ANKLE_INVERT_L] = roll_b
    desired[Dof.ANKLE_INVERT_R] = -roll_b
    if m.pelvis[2] >= STOOD_PELVIS * m.stand_height and m.tilt <= STOOD_TILT and m.support <= 0.0:
        mem.stood_timer[c] = mem.stood_timer[c] + cfg.dt
    else:
        mem.stood_timer[c] = 0.0
    if mem.stood_timer[c] >= STOOD_HOLD and metrics_in[c, Metric.TIME_FALLEN] >= 0.0:
        # a rise stood it up (phase 2 handed over), or it caught itself: two outcomes, counted apart
        if mem.risen[c] == 1 and metrics_in[c, Metric.TIME_STOOD] < 0.0:
            metrics_out[c, Metric.TIME_STOOD] = t - STOOD_HOLD
        elif mem.risen[c] == 0 and metrics_in[c, Metric.TIME_CAUGHT] < 0.0 and metrics_in[c, Metric.TIME_STOOD] < 0.0:
            metrics_out[c, Metric.TIME_CAUGHT] = t - STOOD_HOLD
    return desired
