"""User-specified perturbations (pushes, blasts): the only external forces applied to characters."""

from __future__ import annotations

import warp as wp

from ..model import EventKind, RisePhase
from .common import BODY_COUNT

wp.set_module_options({"enable_backward": False})

PUSH = wp.constant(int(EventKind.PUSH))
BLAST = wp.constant(int(EventKind.BLAST))


@wp.kernel
def _apply_events(
    # Model:
    body_com: wp.array[wp.vec3],
    body_mass: wp.array2d[float],
    event_kind: wp.array[wp.int32],
    event_character: wp.array[wp.int32],
    event_body: wp.array[wp.int32],
    event_time: wp.array[float],
    event_duration: wp.array[float],
    event_vector: wp.array[wp.vec3],
    event_magnitude: wp.array[float],
    event_radius: wp.array[float],
    event_count: int,
    # State in:
    time_in: wp.array[float],
    body_q_in: wp.array[wp.transform],
    # State out:
    body_f_out: wp.array[wp.spatial_vector],
):
    c, b = wp.tid()
    t = time_in[0]
    i = c * BODY_COUNT + b
    f = wp.vec3(0.0)
    for e in range(event_count):
        t0 = event_time[e]
        if t >= t0 and t < t0 + event_duration[e]:
            kind = event_kind[e]
            if kind == PUSH:
                target = event_character[e]
                if (target < 0 or target == c) and event_body[e] == b:
                    f += event_vector[e]
            elif kind == BLAST:
                p = wp.transform_point(body_q_in[i], body_com[i])
                d = p - event_vector[e]
                dist = wp.length(d)
                radius = event_radius[e]
                if dist < radius and dist > 1.0e-6:
                    f += (body_mass[c, b] * event_magnitude[e] * (1.0 - dist / radius) / dist) * d
    if wp.length(f) > 0.0:
        body_f_out[i] = body_f_out[i] + wp.spatial_vector(f, wp.vec3(0.0))


def apply_events(model, state, control=None):
    """Adds the forces of every active event to ``state.physics.body_f`` (cleared each step)."""
    if model.event_count == 0:
        return
    wp.launch(
        _apply_events,
        dim=(model.character_count, BODY_COUNT),
        inputs=[
            model.physics.body_com,
            model.body_mass,
            model.event_kind,
            model.event_character,
            model.event_body,
            model.event_time,
            model.event_duration,
            model.event_vector,
            model.event_magnitude,
            model.event_radius,
            model.event_count,
            state.time,
            state.physics.body_q,
        ],
        outputs=[state.physics.body_f],
        device=model.device,
    )


QUARANTINED = wp.constant(int(RisePhase.QUARANTINED))
KINEMATIC = wp.constant(2)


@wp.kernel
def _freeze_quarantined(
    # Model:
    park: int,
    # State in:
    phase_in: wp.array[wp.int32],
    # State out:
    body_q_out: wp.array[wp.transform],
    body_qd_out: wp.array[wp.spatial_vector],
    body_flags_out: wp.array[wp.int32],
    body_inv_mass_out: wp.array[float],
    body_inv_inertia_out: wp.array[wp.mat33],
):
    c, b = wp.tid()
    if phase_in[c] != QUARANTINED:
        return
    i = c * BODY_COUNT + b
    q = body_q_out[i]
    finite = wp.isfinite(wp.transform_get_translation(q)) and wp.isfinite(wp.transform_get_rotation(q))
    if park == 1 or not finite:
        # Park the broken character far away in the air (not below the ground: the ground plane is a half-space
        # and would push back): non-finite values can no longer reach the broad phase or its neighbours. Only
        # between frames, before the collision pass: the frame's contacts were found with the body where it
        # was, and a contact whose body jumps 1 km mid-frame is a huge penetration that the solver resolves by
        # flinging the (finite) neighbour it touches. A non-finite pose is parked at once (it cannot stay).
        body_q_out[i] = wp.transform(wp.vec3(-1000.0 - 3.0 * float(c), 0.0, 10.0 + 0.3 * float(b)), wp.quat_identity())
    body_qd_out[i] = wp.spatial_vector()
    body_flags_out[i] = KINEMATIC
    # infinite mass: joint and contact corrections no longer move it
    body_inv_mass_out[i] = 0.0
    body_inv_inertia_out[i] = wp.mat33(0.0)


def freeze_quarantined(model, phase_state, state, park: bool = False):
    """Freezes the characters that ``phase_state`` marks quarantined out of ``state``'s physics — before the
    solver step, so a non-finite velocity never enters the contact solve.

    Within a frame (``park=False``) a quarantined character is held where it is, kinematic with zero velocity
    (a non-finite pose is parked at once). Between frames (``park=True``, before the collision pass) it is
    parked far away, so the next contacts no longer include it. Quarantine is permanent: it also zeroes those
    bodies' inverse mass in the model, the one deliberate write to model arrays after finalize."""
    wp.launch(
        _freeze_quarantined,
        dim=(model.character_count, BODY_COUNT),
        inputs=[int(park), phase_state.phase],
        outputs=[
            state.physics.body_q,
            state.physics.body_qd,
            model.physics.body_flags,
            model.physics.body_inv_mass,
            model.physics.body_inv_inertia,
        ],
        device=model.device,
    )
