"""Frozen configuration dataclasses shared by the builder, the simulator and scene files."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SOLVERS", "DetectionConfig", "DriveConfig", "PhysicsConfig"]

SOLVERS = ("xpbd", "mujoco")
"""Physics solvers crowdrise can step with."""


@dataclass(frozen=True)
class PhysicsConfig:
    """How the crowd is stepped."""

    solver: str = "xpbd"
    """Physics solver: ``"xpbd"`` (default, stable on CPU and GPU) or ``"mujoco"`` (MuJoCo C on CPU with one
    shared world, mujoco_warp on CUDA)."""
    fps: float = 60.0
    """Frame rate [Hz]: collision detection, recording and host callbacks run once per frame. 10–240."""
    substeps: int = 10
    """Solver steps per frame; dt = 1 / (fps · substeps). 1–64."""
    iterations: int = 4
    """XPBD constraint iterations per step. 1–32."""
    shared_world: bool = True
    """All characters in one world with character-character contact; ``False`` puts each in its own world."""
    friction: float = 1.0
    """Coulomb friction of every shape against ground and each other [1]. 0.2–3."""
    gravity: float = -9.81
    """Gravity along +Z [m/s^2]."""
    rigid_contact_max: int = 0
    """Contact buffer size; 0 sizes it from the character count: 128 per character (a body lying on the ground
    touches it at up to 4 points per box)."""
    deterministic: bool = False
    """Ordered accumulation for reruns that match on a GPU: XPBD replaces its atomic accumulations with ordered
    gathers (``warp.DeterministicMode.RUN_TO_RUN``) and the collision pipeline sorts its contacts. Results differ
    from the default mode's (contacts in another order) and it is slower; the CPU is deterministic either way."""

    @property
    def dt(self) -> float:
        """Solver time step [s]."""
        return 1.0 / (self.fps * self.substeps)


@dataclass(frozen=True)
class DriveConfig:
    """PD servo tuning shared by all characters; gains scale with each DoF's driven inertia."""

    stiffness_hz: float = 2.0
    """Natural frequency of the PD servo around its driven inertia [Hz]: kp = (2π f)^2 · I, capped so the
    explicit spring stays stable for the lighter side of the joint at dt (see ``builder.drive_gains``). 0.2–20."""
    damping_ratio: float = 0.5
    """Damping ratio of the solver's implicit joint damping: kd = 2 ζ √(kp · I_light). 0–4."""
    falling_tone: float = 0.25
    """Fraction of the standing stiffness kept while falling (protective muscle tone). 0–1."""
    resting_tone: float = 0.08
    """Fraction of the standing stiffness kept while lying and settling. 0–1."""
    balance_gain: float = 1.5
    """Ankle-strategy gain: target ankle angle change per metre of CoM offset from the feet [rad/m]."""
    balance_damping: float = 0.35
    """Ankle-strategy gain on CoM velocity [rad/(m/s)]."""
    target_rate: float = 2.0
    """Fastest a PD target may move [rad/s]; phase switches blend instead of snapping. 0.5–20."""


@dataclass(frozen=True)
class DetectionConfig:
    """Fall and rest detection thresholds."""

    fall_tilt_deg: float = 50.0
    """A standing character has fallen when its torso tilts past this angle from vertical [deg]. 10–90."""
    fall_com_margin: float = 0.08
    """…or when its CoM projection leaves the feet support polygon by more than this [m]."""
    rest_linear_speed: float = 0.12
    """At rest: every body's linear speed stays below this [m/s]."""
    rest_angular_speed: float = 0.6
    """At rest: every body's angular speed stays below this [rad/s]."""
    rest_window: float = 0.5
    """…for this long [s] (the paper waits for the character to stop rolling or sliding)."""
    unstable_speed: float = 60.0
    """A body faster than this [m/s], or any non-finite value, quarantines the character."""


@dataclass(frozen=True)
class RiseStyle:
    """Style of a character's rise (the paper's §5.1 and §9 parameters). Balance constraints always win."""

    rise_speed: float = 0.35
    """Speed of the low-dimensional model's point mass [m/s]. 0.05–1.5."""
    com_height: float = 1.0
    """Height of the point mass while crawling, relative to the default (0.6 × leg length). 0.6–1.3."""
    leg_extension: float = 1.0
    """Fraction of the full leg length the telescopic legs may extend to. 0.8–1.0."""
    arm_extension: float = 1.0
    """Fraction of the full arm reach the telescopic arms may extend to. 0.7–1.0."""
    swing_height: float = 0.08
    """Bézier lift of a swinging hand or foot [m]. 0.02–0.4."""
    sway: float = 0.04
    """Amplitude of secondary trunk sway [rad]. 0–0.2."""
    look_around: float = 0.25
    """Amplitude of secondary head turning [rad]. 0–0.8."""
    knee_swivel: float = 0.0
    """Rotation of the knee plane about the hip–ankle axis (bow-legged > 0) [rad]. -0.6–0.6."""
    elbow_swivel: float = 0.0
    """Rotation of the elbow plane about the shoulder–hand axis (elbows out > 0) [rad]. -0.8–0.8."""
    tired: float = 0.0
    """Tired / sluggish: slows every rise motion by up to 60 %. 0–1."""

    def values(self) -> tuple[float, ...]:
        """Field values in :data:`crowdrise.model.STYLE_NAMES` order."""
        return tuple(float(getattr(self, f)) for f in self.__dataclass_fields__)
