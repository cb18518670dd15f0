"""User-specified perturbations (pushes, blasts): the only external forces applied to characters."""

from __future__ import annotations

import warp as wp

from .common import BODY_COUNT

PUSH = wp.constant(1)
BLAST = wp.constant(2)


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
