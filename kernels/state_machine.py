"""Per-character monitor, phase state machine and PD targets: one thread per character.

The kernel reads the physics state, measures the character (CoM, tilt, support polygon, speeds), does all
phase transitions and writes the joint-drive targets the solver tracks. It never writes body forces or
velocities: characters move only through their joint drives.

PD servo (paper §6): τ = kp (θ_d − θ) − kd θ'. The spring part is applied here as a joint torque in
``Control.joint_f``, scaled by a per-phase muscle "tone" and clamped to the character's torque limit; the
damping part is the solver's joint damping, integrated implicitly so it is stable at any gain. Joint
torques act equally and oppositely on the two bodies of a joint: they are internal forces.
"""

from __future__ import annotations

import math

import warp as wp

from .common import (
    BODY_COUNT,
    CHEST,
    COORD_COUNT,
    DOF_COUNT,
    FOOT_L,
    FOOT_R,
    PELVIS,
    QD_COUNT,
    foot_corners,
    heading_of,
    hull_distance,
    mat82,
)

# RisePhase values (crowdrise.model.RisePhase), mirrored for kernels.
STANDING = wp.constant(1)
FALLING = wp.constant(2)
SETTLING = wp.constant(3)
RESTING = wp.constant(4)
ROLLING = wp.constant(5)
QUARANTINED = wp.constant(8)

# Metric columns (crowdrise.model.METRIC_NAMES).
M_TIME_FALLEN = wp.constant(0)
M_TIME_RESTED = wp.constant(1)
M_TIME_STOOD = wp.constant(2)
M_ATTEMPTS = wp.constant(3)
M_PEAK_TORQUE = wp.constant(4)
M_LIMIT_TIME = wp.constant(8)
METRIC_COUNT = wp.constant(9)

# DoF indices used by the standing balance controller (crowdrise.humanoid.DOF_NAMES).
ANKLE_FLEX_L = wp.constant(21)
ANKLE_INVERT_L = wp.constant(22)
ANKLE_FLEX_R = wp.constant(28)
ANKLE_INVERT_R = wp.constant(29)


@wp.func
def _set_target(
    c: int,
    k: int,
    desired: float,
    tone: float,
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    dof_kp: wp.array2d[float],
    dof_kd: wp.array2d[float],
    dof_torque_limit: wp.array2d[float],
    dof_lower: wp.array2d[float],
    dof_upper: wp.array2d[float],
    joint_f: wp.array[float],
    dof_target: wp.array2d[float],
    dof_torque: wp.array2d[float],
):
    """Applies the saturated PD spring torque of DoF ``k`` of character ``c``; returns the active torque's
    |τ_spring| / τ_max (the passive damping is not muscle effort)."""
    qi = c * COORD_COUNT + 7 + k
    vi = c * QD_COUNT + 6 + k
    theta = joint_q[qi]
    desired = wp.clamp(desired, dof_lower[c, k], dof_upper[c, k])
    limit = dof_torque_limit[c, k]
    spring = wp.clamp(tone * dof_kp[c, k] * (desired - theta), -limit, limit)
    joint_f[vi] = spring
    dof_target[c, k] = desired
    tau = spring - dof_kd[c, k] * joint_qd[vi]
    dof_torque[c, k] = tau
    return wp.abs(spring) / wp.max(limit, 1.0e-6)


@wp.kernel
def _update_characters(
    # Model:
    body_com: wp.array[wp.vec3],
    body_mass: wp.array2d[float],
    body_half_extent: wp.array2d[wp.vec3],
    body_shape_offset: wp.array2d[wp.vec3],
    character_stand_pelvis_height: wp.array[float],
    dof_kp: wp.array2d[float],
    dof_kd: wp.array2d[float],
    dof_torque_limit: wp.array2d[float],
    dof_lower: wp.array2d[float],
    dof_upper: wp.array2d[float],
    fall_tilt: float,
    fall_com_margin: float,
    rest_linear_speed: float,
    rest_angular_speed: float,
    rest_window: float,
    unstable_speed: float,
    falling_tone: float,
    resting_tone: float,
    balance_gain: float,
    balance_damping: float,
    rise_enabled: int,
    dt: float,
    # State in:
    time_in: wp.array[float],
    body_q_in: wp.array[wp.transform],
    body_qd_in: wp.array[wp.spatial_vector],
    joint_q_in: wp.array[float],
    joint_qd_in: wp.array[float],
    phase_in: wp.array[wp.int32],
    phase_time_in: wp.array[float],
    rest_timer_in: wp.array[float],
    metrics_in: wp.array2d[float],
    # State out:
    time_out: wp.array[float],
    phase_out: wp.array[wp.int32],
    phase_time_out: wp.array[float],
    rest_timer_out: wp.array[float],
    com_out: wp.array[wp.vec3],
    com_vel_out: wp.array[wp.vec3],
    tilt_out: wp.array[float],
    support_distance_out: wp.array[float],
    metrics_out: wp.array2d[float],
    # Control out:
    joint_f_out: wp.array[float],
    dof_target_out: wp.array2d[float],
    dof_torque_out: wp.array2d[float],
):
    c = wp.tid()
    t = time_in[0]
    if c == 0:
        time_out[0] = t + dt
    base = c * BODY_COUNT

    # ---- measure
    mass = float(0.0)
    com = wp.vec3(0.0)
    com_vel = wp.vec3(0.0)
    max_lin = float(0.0)
    max_ang = float(0.0)
    finite = int(1)
    for b in range(BODY_COUNT):
        X = body_q_in[base + b]
        v = body_qd_in[base + b]
        m = body_mass[c, b]
        p = wp.transform_point(X, body_com[base + b])
        lin = wp.vec3(v[0], v[1], v[2])
        ang = wp.vec3(v[3], v[4], v[5])
        if not (wp.isfinite(p) and wp.isfinite(lin) and wp.isfinite(ang)):
            finite = 0
        com += m * p
        com_vel += m * lin
        mass += m
        max_lin = wp.max(max_lin, wp.length(lin))
        max_ang = wp.max(max_ang, wp.length(ang))
    com = com / mass
    com_vel = com_vel / mass

    chest_q = wp.transform_get_rotation(body_q_in[base + CHEST])
    up = wp.quat_rotate(chest_q, wp.vec3(0.0, 0.0, 1.0))
    tilt = wp.acos(wp.clamp(up[2], -1.0, 1.0))

    pts = mat82()
    count = int(0)
    pts, count = foot_corners(
        body_q_in, base + FOOT_L, body_shape_offset[c, FOOT_L], body_half_extent[c, FOOT_L], pts, count
    )
    pts, count = foot_corners(
        body_q_in, base + FOOT_R, body_shape_offset[c, FOOT_R], body_half_extent[c, FOOT_R], pts, count
    )
    support = hull_distance(pts, count, com[0], com[1])

    # ---- transitions
    phase = phase_in[c]
    phase_time = phase_time_in[c] + dt
    rest_timer = rest_timer_in[c]
    new_phase = phase
    for j in range(METRIC_COUNT):
        metrics_out[c, j] = metrics_in[c, j]

    if finite == 0 or max_lin > unstable_speed:
        new_phase = QUARANTINED
    elif phase == STANDING:
        if tilt > fall_tilt or support > fall_com_margin:
            new_phase = FALLING
            if metrics_in[c, M_TIME_FALLEN] < 0.0:
                metrics_out[c, M_TIME_FALLEN] = t
    elif phase == FALLING:
        if phase_time > 0.3 and (max_lin < 1.0 or phase_time > 3.0):
            new_phase = SETTLING
    elif phase == SETTLING or phase == RESTING:
        if max_lin < rest_linear_speed and max_ang < rest_angular_speed:
            rest_timer += dt
        else:
            rest_timer = 0.0
        if phase == SETTLING and rest_timer >= rest_window:
            new_phase = RESTING
            if metrics_in[c, M_TIME_RESTED] < 0.0:
                metrics_out[c, M_TIME_RESTED] = t
        elif phase == RESTING:
            if rest_timer == 0.0 and max_lin > 3.0 * rest_linear_speed:
                new_phase = SETTLING
            elif rise_enabled != 0:
                new_phase = ROLLING
                metrics_out[c, M_ATTEMPTS] = metrics_in[c, M_ATTEMPTS] + 1.0
    if new_phase != phase:
        phase_time = 0.0
        if new_phase == SETTLING:
            rest_timer = 0.0
    if phase == QUARANTINED:
        new_phase = QUARANTINED

    phase_out[c] = new_phase
    phase_time_out[c] = phase_time
    rest_timer_out[c] = rest_timer
    com_out[c] = com
    com_vel_out[c] = com_vel
    tilt_out[c] = tilt
    support_distance_out[c] = support

    # ---- targets
    tone = float(1.0)
    if new_phase == FALLING:
        tone = falling_tone
    elif new_phase == SETTLING or new_phase == RESTING:
        tone = resting_tone
    elif new_phase == QUARANTINED:
        tone = 0.0

    # Standing balance (ankle strategy): tilt the body back over the feet centre.
    pitch = float(0.0)
    roll = float(0.0)
    if new_phase == STANDING:
        fwd = heading_of(wp.transform_get_rotation(body_q_in[base + PELVIS]))
        left = wp.vec3(-fwd[1], fwd[0], 0.0)
        foot_mid = 0.5 * (
            wp.transform_get_translation(body_q_in[base + FOOT_L])
            + wp.transform_get_translation(body_q_in[base + FOOT_R])
        )
        # Feet origins are the ankles; the sole centre is a quarter foot ahead of them.
        foot_mid += fwd * body_shape_offset[c, FOOT_L][0]
        e = com - foot_mid
        ex = wp.dot(e, fwd)
        ey = wp.dot(e, left)
        vx = wp.dot(com_vel, fwd)
        vy = wp.dot(com_vel, left)
        pitch = wp.clamp(-(balance_gain * ex + balance_damping * vx), -0.4, 0.4)
        roll = wp.clamp(-(balance_gain * ey + balance_damping * vy), -0.3, 0.3)

    peak = float(0.0)
    for k in range(DOF_COUNT):
        desired = float(0.0)
        if k == ANKLE_FLEX_L or k == ANKLE_FLEX_R:
            desired = pitch
        elif k == ANKLE_INVERT_L:
            desired = roll
        elif k == ANKLE_INVERT_R:
            desired = -roll
        r = _set_target(
            c,
            k,
            desired,
            tone,
            joint_q_in,
            joint_qd_in,
            dof_kp,
            dof_kd,
            dof_torque_limit,
            dof_lower,
            dof_upper,
            joint_f_out,
            dof_target_out,
            dof_torque_out,
        )
        peak = wp.max(peak, r)
    metrics_out[c, M_PEAK_TORQUE] = wp.max(metrics_out[c, M_PEAK_TORQUE], peak)


def update_characters(model, state_in, state_out, control):
    """Measures every character, advances its phase and writes its PD targets into ``control``."""
    det = model.detection_config
    drv = model.drive_config

    wp.launch(
        _update_characters,
        dim=model.character_count,
        inputs=[
            model.physics.body_com,
            model.body_mass,
            model.body_half_extent,
            model.body_shape_offset,
            model.character_stand_pelvis_height,
            model.dof_kp,
            model.dof_kd,
            model.dof_torque_limit,
            model.dof_lower,
            model.dof_upper,
            math.radians(det.fall_tilt_deg),
            det.fall_com_margin,
            det.rest_linear_speed,
            det.rest_angular_speed,
            det.rest_window,
            det.unstable_speed,
            drv.falling_tone,
            drv.resting_tone,
            drv.balance_gain,
            drv.balance_damping,
            int(model.rise_enabled),
            model.dt,
            state_in.time,
            state_in.physics.body_q,
            state_in.physics.body_qd,
            state_in.physics.joint_q,
            state_in.physics.joint_qd,
            state_in.phase,
            state_in.phase_time,
            state_in.rest_timer,
            state_in.metrics,
        ],
        outputs=[
            state_out.time,
            state_out.phase,
            state_out.phase_time,
            state_out.rest_timer,
            state_out.com,
            state_out.com_vel,
            state_out.tilt,
            state_out.support_distance,
            state_out.metrics,
            control.physics.joint_f,
            control.dof_target,
            control.dof_torque,
        ],
        device=model.device,
    )
