"""The rise model's limbs: Bézier swing clocks, planting the feet, and ground contact of a leg."""

from __future__ import annotations

import warp as wp

from ..rise_params import RiseParam as RP
from .common import CONTACT_HEIGHT, FOOT_L, SHIN_L, heading_of
from .indices import LEG_BODIES, LimbMode
from .types import CharacterModel, RiseWork

wp.set_module_options({"enable_backward": False})

SWING_SPEED_MIN = wp.constant(0.05)
"""Floor of a swing's travel speed [m/s] (a zero rise speed would never finish a swing)."""


@wp.func
def swing_clock(c: int, i: int, mdl: CharacterModel, mem: RiseWork, speed: float, min_duration: float, dt: float):
    """Advances limb ``i``'s swing parameter (``swing_rate`` × the rise speed, at least ``min_duration`` s) to at
    most 1."""
    dist = wp.length(mem.limb_target[c, i] - mem.limb_from[c, i])
    duration = wp.max(min_duration, dist / wp.max(mdl.params[c, RP.SWING_RATE] * speed, SWING_SPEED_MIN))
    mem.limb_t[c, i] = wp.min(1.0, mem.limb_t[c, i] + dt / duration)


@wp.func
def advance_swing(c: int, i: int, mdl: CharacterModel, mem: RiseWork, speed: float, min_duration: float, dt: float):
    """Advances limb ``i``'s Bézier swing (``swing_clock``); plants it at the end. Returns 1 once planted."""
    swing_clock(c, i, mdl, mem, speed, min_duration, dt)
    if mem.limb_t[c, i] >= 1.0:
        mem.limb_mode[c, i] = LimbMode.PLANTED
        return 1
    return 0


@wp.func
def start_swing(c: int, i: int, mem: RiseWork, start: wp.vec3, goal: wp.vec3):
    """Starts limb ``i``'s swing from ``start`` to the ground point ``goal`` [m]."""
    mem.limb_from[c, i] = start
    mem.limb_target[c, i] = goal
    mem.limb_t[c, i] = 0.0
    mem.limb_mode[c, i] = LimbMode.SWING


@wp.func
def plant_feet(c: int, base: int, mem: RiseWork, body_q: wp.array[wp.transform]):
    """Plants both feet where they are: the ankles become the legs' support anchors, and each foot's toe
    direction is the one its ankle holds it flat along."""
    for i in range(2):
        X = body_q[base + FOOT_L + LEG_BODIES * i]
        mem.limb_target[c, 2 + i] = wp.transform_get_translation(X)
        mem.limb_mode[c, 2 + i] = LimbMode.PLANTED
        mem.foot_heading[c, i] = heading_of(wp.transform_get_rotation(X))


@wp.func
def leg_touches(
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
        knee = wp.transform_get_translation(body_q[base + SHIN_L + LEG_BODIES * i])
        return int(knee[2] < shin_radius + 2.0 * CONTACT_HEIGHT)
    X = body_q[base + FOOT_L + LEG_BODIES * i]
    low = float(1.0e6)
    for k in range(8):
        sx = 1.0 - 2.0 * float(k % 2)
        sy = 1.0 - 2.0 * float((k // 2) % 2)
        sz = 1.0 - 2.0 * float(k // 4)
        p = wp.transform_point(X, foot_offset + wp.vec3(sx * foot_half[0], sy * foot_half[1], sz * foot_half[2]))
        low = wp.min(low, p[2])
    return int(low < 2.0 * CONTACT_HEIGHT)
