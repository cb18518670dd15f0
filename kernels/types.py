"""The controller's data as Warp structs: the per-character model it reads, the rise memory it owns, and one
tick's measurement of a character.

Grouping the arrays keeps every phase function's signature short; a struct of arrays costs nothing at run time
(the arrays are passed by reference).
"""

from __future__ import annotations

import warp as wp

from ..humanoid import DOF_NAMES

vec31 = wp.types.vector(length=len(DOF_NAMES), dtype=wp.float32)
"""One value per actuated DoF of a character (``crowdrise.humanoid.DOF_NAMES``)."""


@wp.struct
class CharacterModel:
    """Read-only per-character data of :class:`crowdrise.CrowdModel` the controller uses."""

    body_com: wp.array[wp.vec3]
    """Body CoM in the body frame [m], shape (character_count * body_count,)."""
    joint_X_p: wp.array[wp.transform]
    """Joint anchor in the parent body's frame, shape (character_count * body_count,)."""
    joint_axis: wp.array[wp.vec3]
    """Joint DoF axes, shape (character_count * qd_count,)."""
    body_mass: wp.array2d[float]
    """Segment masses [kg], shape (character_count, body_count)."""
    body_half_extent: wp.array2d[wp.vec3]
    """Shape half extents [m], shape (character_count, body_count)."""
    body_shape_offset: wp.array2d[wp.vec3]
    """Shape centre in the body frame [m], shape (character_count, body_count)."""
    stand_pelvis_height: wp.array[float]
    """Pelvis height in the rest pose [m], shape (character_count,)."""
    limb_length: wp.array2d[float]
    """Limb lengths [m], columns ``Limb``, shape (character_count, 9)."""
    style: wp.array2d[float]
    """Style parameters, columns ``Style``, shape (character_count, 10)."""
    style_phase: wp.array[float]
    """Phase offset of the style layer's sway and look-around [rad], shape (character_count,)."""
    params: wp.array2d[float]
    """Rise parameters, columns ``crowdrise.RiseParam``, shape (character_count, RISE_PARAMETER_COUNT)."""
    dof_kp: wp.array2d[float]
    """PD stiffness [N·m/rad], shape (character_count, dof_count)."""
    dof_kd: wp.array2d[float]
    """PD damping [N·m·s/rad], shape (character_count, dof_count)."""
    dof_torque_limit: wp.array2d[float]
    """Peak joint torque [N·m], shape (character_count, dof_count)."""
    dof_lower: wp.array2d[float]
    """Lower joint limit [rad], shape (character_count, dof_count)."""
    dof_upper: wp.array2d[float]
    """Upper joint limit [rad], shape (character_count, dof_count)."""
    gravity: float
    """Magnitude of gravity [m/s²] (``PhysicsConfig.gravity``)."""


@wp.struct
class RiseWork:
    """The rise controller's memory (:class:`crowdrise.model.RiseMemory`): controller-owned work, like a solver's.

    One row per character; only that character's thread reads or writes it, in place, so it is not
    double-buffered. One field, one meaning. Limb order: hand_l, hand_r, foot_l, foot_r.
    """

    heading: wp.array[wp.vec3]
    pelvis_cmd: wp.array[wp.vec3]
    pitch_cmd: wp.array[float]
    limb_target: wp.array2d[wp.vec3]
    limb_from: wp.array2d[wp.vec3]
    limb_t: wp.array2d[float]
    limb_mode: wp.array2d[wp.int32]
    attempt_clock: wp.array[float]
    roll_top: wp.array[wp.int32]
    roll_progress: wp.array[float]
    push_clock: wp.array[float]
    push_best: wp.array[float]
    push_stall: wp.array[float]
    push_from_roll: wp.array[wp.int32]
    tuck_clock: wp.array[float]
    tuck_heading: wp.array[wp.vec3]
    crawl_best: wp.array[float]
    crawl_stall: wp.array[float]
    lift_pitch0: wp.array[float]
    lift_height0: wp.array[float]
    lift_spine: wp.array[wp.vec2]
    lift_anchor: wp.array[wp.vec3]
    lift_lean: wp.array[float]
    risen: wp.array[wp.int32]
    stood_timer: wp.array[float]
    foot_heading: wp.array2d[wp.vec3]
    slip_anchor: wp.array2d[wp.vec3]
    slip: wp.array2d[float]


@wp.struct
class Measurement:
    """One tick's measurement of one character (``measure_character``)."""

    mass: float
    """Total mass [kg]."""
    com: wp.vec3
    """Whole-body centre of mass [m]."""
    com_vel: wp.vec3
    """CoM velocity [m/s]."""
    max_lin: float
    """Fastest body's linear speed [m/s]."""
    max_ang: float
    """Fastest body's angular speed [rad/s]."""
    finite: int
    """0 if any body's pose or velocity is not finite."""
    tilt: float
    """Chest tilt from vertical [rad]."""
    support: float
    """Signed distance of the CoM outside the feet's support polygon [m] (negative inside)."""
    stance_support: float
    """... of the polygon of the sole corners lower than ROCK_HEIGHT [m] (the stance a rocking foot keeps)."""
    support_all: float
    """... of the polygon of the feet and the palms on the ground [m]."""
    foot_points: int
    """Sole corners on the ground."""
    all_points: int
    """Sole corners and palms on the ground."""
    tip_l: wp.vec3
    """Left palm point [m]."""
    tip_r: wp.vec3
    """Right palm point [m]."""
    r_hand: float
    """Forearm-with-hand capsule radius [m]."""
    reach: float
    """Elbow-to-palm distance [m]."""
    pelvis: wp.vec3
    """Pelvis position [m]."""
    pelvis_q: wp.quat
    """Pelvis orientation."""
    belly: wp.vec3
    """Pelvis +X (belly) direction."""
    side_axis: wp.vec3
    """Pelvis +Y (left) direction."""
    long_axis: wp.vec3
    """Pelvis +Z (toward the head) direction."""
    pelvis_pitch: float
    """Pelvis long axis from vertical [rad]."""
    stand_height: float
    """Standing pelvis height [m]."""


@wp.struct
class ControllerConfig:
    """Crowd-wide settings of the controller (``DetectionConfig``, ``DriveConfig`` and the model's switches)."""

    fall_tilt: float
    """Chest tilt that starts a fall [rad]."""
    fall_com_margin: float
    """CoM distance outside the feet that starts a fall [m]."""
    rest_linear_speed: float
    """Every body slower than this [m/s] ..."""
    rest_angular_speed: float
    """... and turning slower than this [rad/s] ..."""
    rest_window: float
    """... for this long [s]: at rest."""
    unstable_speed: float
    """A body faster than this [m/s] quarantines its character."""
    falling_tone: float
    """PD tone while falling [1]."""
    resting_tone: float
    """PD tone while settling or resting [1]."""
    balance_gain: float
    """Standing balance: ankle correction per metre of CoM offset [rad/m]."""
    balance_damping: float
    """... per m/s of CoM velocity [rad s/m]."""
    target_rate: float
    """Largest rate of change of a PD target [rad/s]."""
    rise_enabled: int
    """1 if resting characters start the rise."""
    com_mapping: int
    """Phase 2's point mass: 0 hip midpoint, 1 whole-body CoM."""
    crowd_aware: int
    """1 in a shared world: a roll waits until its side is clear of people on their feet."""
    dt: float
    """Tick [s]."""
