"""The per-character controller tick: measure, transitions, rise controller, support, standing balance,
metrics and the PD servo, fused into one launch with one thread per character.

One fused launch is the measured choice: the controller is latency-bound (one thread per character walking
serial loops) and every extra launch per substep costs a kernel's latency at 600 Hz. The controller never
writes body forces or velocities: characters move only through their joint torques and contacts.
"""

from __future__ import annotations

import math
import weakref

import warp as wp

from ..phases import RisePhase
from .indices import METRIC_COUNT, Metric
from .measure import measure_character
from .metrics import support_slip
from .phases import in_phase0, in_rise, on_feet
from .rise_step import rise_step
from .servo import apply_pd
from .standing import standing_step
from .support import support_feedforward
from .transitions import generic_transitions
from .types import CharacterModel, ControllerConfig, RiseWork

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _update_characters(
    # Model:
    cfg: ControllerConfig,
    mdl: CharacterModel,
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
    # Controller-owned work (read and written in place; one row per thread):
    mem: RiseWork,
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
    dt = cfg.dt
    t = time_in[0]
    if c == 0:
        time_out[0] = t + dt
    m = measure_character(c, mdl, body_q_in, body_qd_in)
    phase = phase_in[c]
    phase_time = phase_time_in[c] + dt
    for j in range(METRIC_COUNT):
        metrics_out[c, j] = metrics_in[c, j]
    new_phase, rest_timer = generic_transitions(
        c, t, cfg, mdl, mem, m, phase, phase_time, rest_timer_in[c], body_q_in, phase_in, metrics_in, metrics_out
    )
    # phase 0's clock runs through its sub-phases from the tick the attempt starts
    attempt_time = dt
    if in_phase0(phase) == 1:
        attempt_time = mem.attempt_clock[c] + dt
    new_phase, desired = rise_step(
        c, t, cfg, mdl, mem, m, body_q_in, joint_q_in, phase, new_phase, phase_time, phase_time_in[c], attempt_time
    )
    rising = in_rise(new_phase)

    # phase bookkeeping
    if new_phase != phase:
        phase_time = 0.0
        if new_phase == RisePhase.SETTLING:
            rest_timer = 0.0
    if in_phase0(new_phase) == 1:
        mem.attempt_clock[c] = attempt_time
    phase_out[c] = new_phase
    phase_time_out[c] = phase_time
    rest_timer_out[c] = rest_timer
    com_out[c] = m.com
    com_vel_out[c] = m.com_vel
    tilt_out[c] = m.tilt
    support_distance_out[c] = m.support

    tone = float(1.0)
    if new_phase == RisePhase.FALLING:
        tone = cfg.falling_tone
    elif new_phase == RisePhase.SETTLING or new_phase == RisePhase.RESTING:
        tone = cfg.resting_tone
    elif new_phase == RisePhase.QUARANTINED:
        tone = 0.0

    ff = support_feedforward(c, mdl, mem, m, body_q_in, joint_q_in, new_phase, phase_time)
    if on_feet(new_phase) == 1:
        desired = standing_step(c, t, cfg, mdl, mem, m, body_q_in, metrics_in, metrics_out, desired)
    if rising == 1:
        metrics_out[c, Metric.RISE_TIME] = metrics_out[c, Metric.RISE_TIME] + dt
        if m.support_all <= 0.0:
            metrics_out[c, Metric.BALANCED_TIME] = metrics_out[c, Metric.BALANCED_TIME] + dt
    support_slip(c, mdl, mem, m, body_q_in, new_phase, rising, metrics_out)
    peak, peak_total, violated = apply_pd(
        c,
        mdl,
        desired,
        tone,
        ff,
        cfg.target_rate * dt,
        joint_q_in,
        joint_qd_in,
        joint_f_out,
        dof_target_out,
        dof_torque_out,
    )
    if new_phase != RisePhase.QUARANTINED:
        metrics_out[c, Metric.PEAK_TORQUE_RATIO] = wp.max(metrics_out[c, Metric.PEAK_TORQUE_RATIO], peak)
        total = wp.max(metrics_out[c, Metric.PEAK_TOTAL_TORQUE_RATIO], peak_total)
        metrics_out[c, Metric.PEAK_TOTAL_TORQUE_RATIO] = total
        metrics_out[c, Metric.LIMIT_VIOLATION_TIME] = metrics_out[c, Metric.LIMIT_VIOLATION_TIME] + violated * dt


def controller_config(model) -> ControllerConfig:
    """The crowd-wide settings of ``model`` as the kernels' struct."""
    det = model.detection_config
    drv = model.drive_config
    cfg = ControllerConfig()
    cfg.fall_tilt = math.radians(det.fall_tilt_deg)
    cfg.fall_com_margin = det.fall_com_margin
    cfg.rest_linear_speed = det.rest_linear_speed
    cfg.rest_angular_speed = det.rest_angular_speed
    cfg.rest_window = det.rest_window
    cfg.unstable_speed = det.unstable_speed
    cfg.falling_tone = drv.falling_tone
    cfg.resting_tone = drv.resting_tone
    cfg.balance_gain = drv.balance_gain
    cfg.balance_damping = drv.balance_damping
    cfg.target_rate = drv.target_rate
    cfg.rise_enabled = int(model.rise_enabled)
    cfg.com_mapping = int(model.com_mapping)
    # separate worlds: other characters' positions are not this one's surroundings
    cfg.crowd_aware = int(model.physics_config.shared_world and model.character_count > 1)
    cfg.dt = model.dt
    return cfg


def character_model(model) -> CharacterModel:
    """The per-character arrays of ``model`` as the kernels' struct (shares the arrays)."""
    mdl = CharacterModel()
    mdl.body_com = model.physics.body_com
    mdl.joint_X_p = model.physics.joint_X_p
    mdl.joint_axis = model.physics.joint_axis
    mdl.body_mass = model.body_mass
    mdl.body_half_extent = model.body_half_extent
    mdl.body_shape_offset = model.body_shape_offset
    mdl.stand_pelvis_height = model.character_stand_pelvis_height
    mdl.limb_length = model.character_limb_length
    mdl.style = model.style
    mdl.style_phase = model.character_style_phase
    mdl.params = model.rise_params
    mdl.dof_kp = model.dof_kp
    mdl.dof_kd = model.dof_kd
    mdl.dof_torque_limit = model.dof_torque_limit
    mdl.dof_lower = model.dof_lower
    mdl.dof_upper = model.dof_upper
    mdl.gravity = -model.physics_config.gravity
    return mdl


_STRUCTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""The kernels' structs of each model, built on its first tick (a copy of a model gets its own)."""


def update_characters(model, state_in, state_out, control):
    """Measures every character, advances its phase, runs the rise controller and applies its PD torques.

    Args:
        model: The :class:`~crowdrise.CrowdModel`.
        state_in: State at the start of the tick (read; its rise memory is controller-owned work, updated in
            place).
        state_out: State written: time, phase, phase time, rest timer, CoM, tilt, support distance, metrics.
        control: Control written: joint torques, PD targets and drive torques.
    """
    cache = _STRUCTS.get(model)
    if cache is None or cache["params"] is not model.rise_params:
        cache = {"params": model.rise_params, "cfg": controller_config(model), "mdl": character_model(model)}
        _STRUCTS[model] = cache
    wp.launch(
        _update_characters,
        dim=model.character_count,
        inputs=[
            cache["cfg"],
            cache["mdl"],
            state_in.time,
            state_in.physics.body_q,
            state_in.physics.body_qd,
            state_in.physics.joint_q,
            state_in.physics.joint_qd,
            state_in.phase,
            state_in.phase_time,
            state_in.rest_timer,
            state_in.metrics,
            state_in.rise.work(),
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
