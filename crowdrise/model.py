"""Crowd data: the immutable :class:`CrowdModel`, the time-varying :class:`CrowdState` and :class:`CrowdControl`.

Characters are a batch axis. Every character has the same topology (14 bodies, 31 actuated DoFs), so the
flat newton arrays are character-major: body ``b`` of character ``c`` is ``c * body_count + b``.
"""

from __future__ import annotations

from enum import IntEnum

import newton
import numpy as np
import warp as wp

from .config import DetectionConfig, DriveConfig, PhysicsConfig
from .humanoid import BODY_NAMES, DOF_NAMES
from .phases import RisePhase, phase_group, phase_label

__all__ = [
    "CrowdControl",
    "CrowdModel",
    "CrowdState",
    "EventKind",
    "RiseMemory",
    "RisePhase",
    "phase_group",
    "phase_label",
]


class EventKind(IntEnum):
    """Kinds of user-specified perturbations (the only external forces on characters)."""

    NONE = 0
    PUSH = 1
    """A force on one body of one character (or all) over a time window."""
    BLAST = 2
    """A radial force from a point, falling off linearly to zero at the radius, on every body in range."""


# Columns of the per-character float metrics array.
METRIC_NAMES = (
    "time_fallen",
    "time_rested",
    "time_stood",
    "attempts",
    "peak_torque_ratio",
    "balanced_time",
    "rise_time",
    "support_slip",
    "limit_violation_time",
    "time_quarantined",
    "time_caught",
    "peak_total_torque_ratio",
)
"""Columns of :attr:`CrowdState.metrics`. Times are simulation times [s] (-1 = not yet). ``time_stood`` is the
start of the first 2 s stood-up hold after a fall that a rise ended (phase 2 handed over to standing);
``time_caught`` the same hold for a body that got back on its feet without a rise (it caught itself).
``peak_torque_ratio`` is the active (spring + feed-forward) torque over the limit, clamped to 1;
``peak_total_torque_ratio`` adds the joint damping (integrated implicitly by the solver, estimated from the
velocity at the start of each step, not clamped)."""


class CrowdModel:
    """Static description of a crowd, built once by :meth:`crowdrise.CrowdBuilder.finalize`."""

    body_count = len(BODY_NAMES)
    """Bodies per character."""
    dof_count = len(DOF_NAMES)
    """Actuated DoFs per character."""
    coord_count = 7 + len(DOF_NAMES)
    """Joint coordinates per character (free root: 3 position + 4 quaternion)."""
    qd_count = 6 + len(DOF_NAMES)
    """Joint velocity DoFs per character (free root: 6)."""

    def __init__(self):
        self.physics: newton.Model | None = None
        """The underlying newton model (all characters plus the ground)."""
        self.device = None
        """Warp device the arrays live on."""
        self.character_count = 0
        """Number of characters."""
        self.physics_config = PhysicsConfig()
        self.drive_config = DriveConfig()
        self.detection_config = DetectionConfig()
        self.morphologies: list = []
        """Per-character :class:`~crowdrise.humanoid.Morphology` (host side, for export and reports)."""
        self.layouts: list = []
        """Per-character :class:`~crowdrise.humanoid.CharacterLayout` (host side)."""

        self.character_height: wp.array[float] | None = None
        """Standing height [m], shape (character_count,)."""
        self.character_mass: wp.array[float] | None = None
        """Total mass [kg], shape (character_count,)."""
        self.character_stand_pelvis_height: wp.array[float] | None = None
        """Pelvis (hip centre) height in the rest pose [m], shape (character_count,)."""
        self.character_limb_length: wp.array2d[float] | None = None
        """thigh, shin, upper arm, forearm, foot, ankle height, hip half-width, shoulder half-width,
        shoulder height [m], shape (character_count, 9)."""
        self.body_mass: wp.array2d[float] | None = None
        """Segment masses [kg], shape (character_count, body_count)."""
        self.body_half_extent: wp.array2d[wp.vec3] | None = None
        """Shape half extents (box), (radius, half height, 0) (capsule) or (radius, 0, 0) (sphere) [m],
        shape (character_count, body_count)."""
        self.body_shape_offset: wp.array2d[wp.vec3] | None = None
        """Shape centre in the body frame [m], shape (character_count, body_count)."""
        self.dof_torque_limit: wp.array2d[float] | None = None
        """Peak joint torque [N·m], shape (character_count, dof_count)."""
        self.dof_kp: wp.array2d[float] | None = None
        """PD stiffness [N·m/rad], shape (character_count, dof_count); the kernel applies the spring as a
        joint torque clamped to ``dof_torque_limit``."""
        self.dof_kd: wp.array2d[float] | None = None
        """PD damping [N·m·s/rad], shape (character_count, dof_count); integrated implicitly by the solver
        as its joint-drive damping (``physics.joint_target_kd``)."""
        self.dof_lower: wp.array2d[float] | None = None
        """Lower joint limit [rad], shape (character_count, dof_count)."""
        self.dof_upper: wp.array2d[float] | None = None
        """Upper joint limit [rad], shape (character_count, dof_count)."""

        self.event_kind: wp.array[wp.int32] | None = None
        """:class:`EventKind` per event, shape (event_count,)."""
        self.event_character: wp.array[wp.int32] | None = None
        """Target character of a push (-1 = all), shape (event_count,)."""
        self.event_body: wp.array[wp.int32] | None = None
        """Target body (index within the character) of a push, shape (event_count,)."""
        self.event_time: wp.array[float] | None = None
        """Start time [s], shape (event_count,)."""
        self.event_duration: wp.array[float] | None = None
        """Duration [s], shape (event_count,)."""
        self.event_vector: wp.array[wp.vec3] | None = None
        """Push force [N] or blast centre [m], shape (event_count,)."""
        self.event_magnitude: wp.array[float] | None = None
        """Blast peak force per kilogram of body mass [N/kg], shape (event_count,)."""
        self.event_radius: wp.array[float] | None = None
        """Blast radius [m], shape (event_count,)."""
        self.event_count = 0
        self.events: list = []
        """Host copies of the events, for reports."""

        self.initial_phase: np.ndarray | None = None
        """Phase each character starts in (STANDING, or FALLING for dropped characters), shape (character_count,)."""
        self.rise_enabled = False
        """Whether resting characters start the rise controller (on by default)."""
        self.rise_params: wp.array2d[float] | None = None
        """Per-character rise parameters, columns :class:`~crowdrise.RiseParam` (:data:`~crowdrise.RISE_PARAMETERS`:
        units and ranges there), shape (character_count, RISE_PARAMETER_COUNT)."""
        self.character_style_phase: wp.array[float] | None = None
        """Phase offset of the style layer's sway and look-around [rad], drawn from each character's seed,
        shape (character_count,)."""
        self.style: wp.array2d[float] | None = None
        """Per-character style parameters, columns :data:`STYLE_NAMES`, shape (character_count, 10)."""
        self.com_mapping = 1
        """How the model's point mass maps onto the body (§5): 0 = hip midpoint (fast), 1 = whole-body CoM."""

    @property
    def dt(self) -> float:
        return self.physics_config.dt

    def state(self) -> CrowdState:
        """Allocates a state initialised to the model's start configuration."""
        return CrowdState(self)

    def control(self) -> CrowdControl:
        """Allocates a control buffer."""
        return CrowdControl(self)


class CrowdState:
    """Time-varying crowd state: physics plus the per-character state machine. Double-buffer it."""

    def __init__(self, model: CrowdModel):
        n = model.character_count
        dev = model.device
        self.physics: newton.State = model.physics.state()
        """newton state: ``body_q`` [m, quat], ``body_qd`` [m/s, rad/s], ``body_f`` [N, N·m], ``joint_q``."""
        self.time = wp.zeros(1, dtype=float, device=dev)
        """Simulation time [s], shape (1,) (on the device so graph replay advances it)."""
        self.phase = wp.array(model.initial_phase, dtype=wp.int32, device=dev)
        """:class:`RisePhase` per character, shape (character_count,)."""
        self.phase_time = wp.zeros(n, dtype=float, device=dev)
        """Time spent in the current phase [s], shape (character_count,)."""
        self.rest_timer = wp.zeros(n, dtype=float, device=dev)
        """Time the character has continuously been under the rest thresholds [s], shape (character_count,)."""
        self.com = wp.zeros(n, dtype=wp.vec3, device=dev)
        """Whole-body centre of mass [m], shape (character_count,)."""
        self.com_vel = wp.zeros(n, dtype=wp.vec3, device=dev)
        """Centre-of-mass velocity [m/s], shape (character_count,)."""
        self.tilt = wp.zeros(n, dtype=float, device=dev)
        """Torso (chest) tilt from vertical [rad], shape (character_count,)."""
        self.support_distance = wp.zeros(n, dtype=float, device=dev)
        """Signed distance of the CoM projection outside the feet support polygon [m] (negative inside;
        large positive when no foot touches the ground), shape (character_count,)."""
        metrics = np.tile(_metric_init(), (n, 1))
        metrics[model.initial_phase == int(RisePhase.FALLING), METRIC_NAMES.index("time_fallen")] = 0.0
        self.metrics = wp.array(metrics, dtype=float, device=dev)
        self.rise = RiseMemory(model)
        """Rise-controller memory; :class:`~crowdrise.CrowdSimulator` shares one between its two states."""
        """Per-character metrics, columns :data:`METRIC_NAMES`, shape (character_count, len(METRIC_NAMES))."""

    def assign(self, other: CrowdState):
        """Copies ``other`` into this state."""
        self.physics.assign(other.physics)
        for name in (
            "time",
            "phase",
            "phase_time",
            "rest_timer",
            "com",
            "com_vel",
            "tilt",
            "support_distance",
            "metrics",
        ):
            wp.copy(getattr(self, name), getattr(other, name))


def _metric_init() -> np.ndarray:
    init = np.zeros(len(METRIC_NAMES), dtype=np.float32)
    for i, name in enumerate(METRIC_NAMES):
        if name.startswith("time_"):
            init[i] = -1.0
    return init


STYLE_NAMES = (
    "rise_speed",
    "com_height",
    "leg_extension",
    "arm_extension",
    "swing_height",
    "sway",
    "look_around",
    "knee_swivel",
    "elbow_swivel",
    "tired",
)
"""Columns of :attr:`CrowdModel.style` (the paper's style parameters, §5.1 and §9)."""


class RiseMemory:
    """The rise controller's memory: controller-owned work, like a solver's scratch, shared by both
    :class:`CrowdState` buffers.

    Each character's thread reads and writes only its own rows, in place, so it is not double-buffered; the
    double-buffered phase arrays in :class:`CrowdState` carry the transitions. One field, one meaning.
    Limb order: hand_l, hand_r, foot_l, foot_r.
    """

    _FIELDS = (
        # name, dtype, columns (0: one value per character), initial value, doc
        ("heading", wp.vec3, 0, 0.0, "Horizontal rise direction (pelvis toward head when the rise starts)."),
        ("pelvis_cmd", wp.vec3, 0, 0.0, "The low-dimensional model's point mass (hip midpoint) as commanded [m]."),
        ("pitch_cmd", float, 0, 0.0, "Commanded trunk pitch from vertical toward the heading [rad]."),
        ("limb_target", wp.vec3, 4, 0.0, "Contact target of each limb (hand: ground point; foot: ankle) [m]."),
        ("limb_from", wp.vec3, 4, 0.0, "Start of the limb's current Bézier swing [m]."),
        ("limb_t", float, 4, 0.0, "Swing progress in [0, 1]."),
        ("limb_mode", wp.int32, 4, 0, "0 free, 1 swinging, 2 planted (a support)."),
        (
            "attempt_clock",
            float,
            0,
            0.0,
            "Time since the attempt's phase 0 began [s] (the roll's and tuck's timeouts).",
        ),
        ("roll_top", wp.int32, 0, 0, "Side that leads the roll (0 left, 1 right)."),
        (
            "roll_progress",
            float,
            0,
            0.0,
            "The roll's progress: 0 bridge, 1 leading arm across, 2 leading leg across; from 3, landed face down "
            "(3 + the seconds braced).",
        ),
        ("push_clock", float, 0, 0.0, "Time since the push-up's hand swing began [s]."),
        ("push_best", float, 0, 0.0, "The push-up's highest shoulder height so far [m]."),
        ("push_stall", float, 0, 0.0, "Time since the push-up's shoulders last rose [s]."),
        ("push_from_roll", wp.int32, 0, 0, "1 if the push-up followed the attempt's roll (0: from rest on the front)."),
        ("tuck_clock", float, 0, 0.0, "The tuck's leg-schedule step clock [s] (phase 1 takes over at tuck_time)."),
        ("tuck_heading", wp.vec3, 0, 0.0, "The chest's horizontal heading when the tuck began (unit vector)."),
        (
            "crawl_best",
            float,
            0,
            0.0,
            "Phase 1: closest the model got to the feet support region since the last swap [m].",
        ),
        ("crawl_stall", float, 0, 0.0, "Phase 1: time without progress toward the feet [s]."),
        ("lift_pitch0", float, 0, 0.0, "Phase 2's trunk pitch at its start [rad]."),
        ("lift_height0", float, 0, 0.0, "Phase 2's pelvis height at its start [m]."),
        ("lift_spine", wp.vec2, 0, 0.0, "Phase 2's start (lumbar, thorax) flexion [rad], unrounded as it rises."),
        (
            "lift_anchor",
            wp.vec3,
            0,
            0.0,
            "Phase 2's integral balance term: the pelvis goal's world anchor (x, y, 0) [m].",
        ),
        ("lift_lean", float, 0, 0.0, "Phase 2's integral balance term: extra trunk lean [rad]."),
        ("risen", wp.int32, 0, 0, "1 from standing up until the next attempt: catching itself then fades the support."),
        ("stood_timer", float, 0, 0.0, "Time the stood-up criteria have held [s]."),
        ("foot_heading", wp.vec3, 2, 0.0, "Horizontal toe direction of each planted foot (left, right)."),
        (
            "slip_anchor",
            wp.vec3,
            4,
            0.0,
            "Contact point (palm, sole centre) of each support limb where it was planted [m].",
        ),
        (
            "slip",
            float,
            4,
            -1.0,
            "Farthest each support limb's contact point has drifted from where it was planted, this support "
            "interval [m] (-1: not a support).",
        ),
    )

    def __init__(self, model):
        n, dev = model.character_count, model.device
        for name, dtype, cols, init, _doc in self._FIELDS:
            shape = n if cols == 0 else (n, cols)
            setattr(
                self,
                name,
                wp.full(shape, init, dtype=dtype, device=dev) if init else wp.zeros(shape, dtype=dtype, device=dev),
            )
        self._work = None

    def work(self):
        """The memory as the kernels' ``RiseWork`` struct (shares the arrays)."""
        if self._work is None:
            from .kernels.types import RiseWork

            w = RiseWork()
            for name, *_ in self._FIELDS:
                setattr(w, name, getattr(self, name))
            self._work = w
        return self._work

    def assign(self, other: RiseMemory):
        """Copies ``other`` into this memory."""
        for name, *_ in self._FIELDS:
            wp.copy(getattr(self, name), getattr(other, name))


class CrowdControl:
    """Per-step control: joint torques written by the controller (``physics.joint_f``)."""

    def __init__(self, model: CrowdModel):
        self.physics: newton.Control = model.physics.control()
        """newton control; ``joint_f`` holds the PD spring torques [N·m] (root DoFs stay zero)."""
        self.dof_target = wp.zeros((model.character_count, model.dof_count), dtype=float, device=model.device)
        """Desired joint angle before torque-limit saturation [rad], shape (character_count, dof_count)."""
        self.dof_torque = wp.zeros((model.character_count, model.dof_count), dtype=float, device=model.device)
        """Drive torque τ = clamp(kp (θ_d − θ)) − kd θ' [N·m] (the damping part is integrated implicitly by
        the solver), shape (character_count, dof_count)."""
