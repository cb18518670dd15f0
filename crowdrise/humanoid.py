"""Procedural 14-link humanoid built from an anthropometric table.

The character stands in its own frame with the feet on the ground (z = 0), facing +X, left is +Y. Segment
lengths and masses come from Winter's segment fractions (*Biomechanics and Motor Control of Human Movement*,
table 4.1), scaled so the standing height and total mass come out exactly as requested. Shapes are boxes,
capsules and a sphere; each shape's density is chosen so its segment gets the table's mass, so inertia is
always that of the collision shape.

Every body frame has its origin at the body's proximal joint and is aligned with the character frame in
the rest pose, which keeps joint frames trivial: the joint anchor is the identity on the child side and a
pure translation on the parent side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

__all__ = [
    "BODY_DOF_COUNT",
    "BODY_DOF_START",
    "BODY_NAMES",
    "BODY_PARENT",
    "DOF_NAMES",
    "LIMB_LENGTH_NAMES",
    "CharacterLayout",
    "Morphology",
    "SegmentShape",
    "character_layout",
    "strength_scale",
]


@dataclass(frozen=True)
class Morphology:
    """Body proportions of one character. All scales are relative to Winter's average adult."""

    height: float = 1.75
    """Standing height, sole to crown [m]. Allowed 0.5–2.5."""
    mass: float = 70.0
    """Total body mass [kg]. Allowed 10–250."""
    leg_scale: float = 1.0
    """Leg (thigh + shank) length relative to the table; the trunk shrinks to keep the height. 0.7–1.4."""
    arm_scale: float = 1.0
    """Arm length relative to the table (does not change the height). 0.7–1.4."""
    torso_scale: float = 1.0
    """Trunk length relative to the table; the legs shrink to keep the height. 0.7–1.4."""
    girth_scale: float = 1.0
    """Limb radii and trunk depth/width relative to the table ("heavy" bodies are wider). 0.6–1.8."""
    strength: float = 1.0
    """Torque limits relative to the nominal human strength for this mass and height (:func:`strength_scale`). 0.3–3."""

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "height": (0.5, 2.5),
        "mass": (10.0, 250.0),
        "leg_scale": (0.7, 1.4),
        "arm_scale": (0.7, 1.4),
        "torso_scale": (0.7, 1.4),
        "girth_scale": (0.6, 1.8),
        "strength": (0.3, 3.0),
    }

    def __post_init__(self):
        for name, (lo, hi) in self.RANGES.items():
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"Morphology.{name} = {value!r} is outside the allowed range [{lo}, {hi}]")


# Winter's mass fractions; the forearm carries the hand, the trunk is split pelvis/abdomen/thorax.
_MASS_FRACTION = {
    "pelvis": 0.142,
    "abdomen": 0.139,
    "chest": 0.216,
    "head": 0.081,
    "upper_arm": 0.028,
    "forearm": 0.016 + 0.006,
    "thigh": 0.100,
    "shin": 0.0465,
    "foot": 0.0145,
}

BODY_NAMES = (
    "pelvis",
    "abdomen",
    "chest",
    "head",
    "upper_arm_l",
    "forearm_l",
    "upper_arm_r",
    "forearm_r",
    "thigh_l",
    "shin_l",
    "foot_l",
    "thigh_r",
    "shin_r",
    "foot_r",
)
"""Body order within one character; index with :attr:`CharacterLayout.body_index`."""

_PARENT = {
    "pelvis": None,
    "abdomen": "pelvis",
    "chest": "abdomen",
    "head": "chest",
    "upper_arm_l": "chest",
    "forearm_l": "upper_arm_l",
    "upper_arm_r": "chest",
    "forearm_r": "upper_arm_r",
    "thigh_l": "pelvis",
    "shin_l": "thigh_l",
    "foot_l": "shin_l",
    "thigh_r": "pelvis",
    "shin_r": "thigh_r",
    "foot_r": "shin_r",
}

_D = math.radians

# Joint DoFs of each non-root body: (dof name, axis in the character frame, lower [rad], upper [rad]).
# Axes are chosen so that a positive angle is the anatomical flexion / abduction / internal rotation.
# Ranges follow the AAOS normal range-of-motion tables (spine split over two joints), except where the solver's
# angle reconstruction cannot represent them: newton reads a 3-DoF joint's angles back as a first/second/third
# axis decomposition with the first and third in [-180°, 180°) and the second (middle) in [-90°, 90°]. A shoulder
# abducted past 90° reads as flexion -180°, abduction 180° - a, rotation -180°, which the solver's own joint
# limits then "correct" at full stiffness (an arm flung round through the body). So the shoulder's abduction
# stops at 75° and its flexion at 160°, each 15-20° short of the reading's discontinuity; an arm overhead is
# reached by flexion (tests/test_rise_math.py checks every range round-trips through newton's FK/IK).
_JOINTS = {
    "abdomen": [
        ("lumbar_flex", (0, 1, 0), _D(-25), _D(45)),
        ("lumbar_bend", (1, 0, 0), _D(-20), _D(20)),
        ("lumbar_twist", (0, 0, 1), _D(-20), _D(20)),
    ],
    "chest": [
        ("thorax_flex", (0, 1, 0), _D(-20), _D(40)),
        ("thorax_bend", (1, 0, 0), _D(-20), _D(20)),
        ("thorax_twist", (0, 0, 1), _D(-25), _D(25)),
    ],
    "head": [
        ("neck_flex", (0, 1, 0), _D(-50), _D(60)),
        ("neck_bend", (1, 0, 0), _D(-40), _D(40)),
        ("neck_twist", (0, 0, 1), _D(-70), _D(70)),
    ],
    "upper_arm_l": [
        ("shoulder_flex_l", (0, -1, 0), _D(-50), _D(160)),
        ("shoulder_abduct_l", (1, 0, 0), _D(-20), _D(75)),
        ("shoulder_rot_l", (0, 0, 1), _D(-80), _D(80)),
    ],
    "forearm_l": [("elbow_l", (0, -1, 0), _D(0), _D(145))],
    "upper_arm_r": [
        ("shoulder_flex_r", (0, -1, 0), _D(-50), _D(160)),
        ("shoulder_abduct_r", (-1, 0, 0), _D(-20), _D(75)),
        ("shoulder_rot_r", (0, 0, -1), _D(-80), _D(80)),
    ],
    "forearm_r": [("elbow_r", (0, -1, 0), _D(0), _D(145))],
    "thigh_l": [
        ("hip_flex_l", (0, -1, 0), _D(-25), _D(125)),
        ("hip_abduct_l", (1, 0, 0), _D(-25), _D(45)),
        ("hip_rot_l", (0, 0, 1), _D(-40), _D(40)),
    ],
    "shin_l": [("knee_l", (0, 1, 0), _D(0), _D(150))],
    "foot_l": [
        ("ankle_flex_l", (0, -1, 0), _D(-45), _D(40)),
        ("ankle_invert_l", (1, 0, 0), _D(-25), _D(25)),
        ("ankle_abduct_l", (0, 0, 1), _D(-20), _D(20)),
    ],
    "thigh_r": [
        ("hip_flex_r", (0, -1, 0), _D(-25), _D(125)),
        ("hip_abduct_r", (-1, 0, 0), _D(-25), _D(45)),
        ("hip_rot_r", (0, 0, -1), _D(-40), _D(40)),
    ],
    "shin_r": [("knee_r", (0, 1, 0), _D(0), _D(150))],
    "foot_r": [
        ("ankle_flex_r", (0, -1, 0), _D(-45), _D(40)),
        ("ankle_invert_r", (-1, 0, 0), _D(-25), _D(25)),
        ("ankle_abduct_r", (0, 0, -1), _D(-20), _D(20)),
    ],
}

DOF_NAMES = tuple(d[0] for b in BODY_NAMES[1:] for d in _JOINTS[b])
"""Actuated DoF order within one character (the free root's 6 DoF come first in newton's layout)."""

BODY_PARENT = tuple(-1 if _PARENT[b] is None else BODY_NAMES.index(_PARENT[b]) for b in BODY_NAMES)
"""Parent body index of each body (-1: the root); joint ``b`` drives body ``b``."""
BODY_DOF_COUNT = tuple(0 if _PARENT[b] is None else len(_JOINTS[b]) for b in BODY_NAMES)
"""Actuated DoFs of each body's joint."""
BODY_DOF_START = tuple(sum(BODY_DOF_COUNT[:i]) for i in range(len(BODY_NAMES)))
"""Index in :data:`DOF_NAMES` of each body's first joint DoF."""

LIMB_LENGTH_NAMES = (
    "thigh",
    "shin",
    "upper_arm",
    "forearm",
    "foot",
    "ankle_height",
    "hip_y",
    "shoulder_y",
    "shoulder_z",
)
"""Columns of ``CrowdModel.character_limb_length`` (keys of :attr:`CharacterLayout.limb_lengths`)."""

TORQUE_REFERENCE_MASS = 75.0
"""Mass of the adult whose joint torques the nominal table holds [kg]. (``Morphology()``'s default body is 70 kg, so
it has 70/75 of the table's limits.)"""
TORQUE_REFERENCE_HEIGHT = 1.75
"""Height of that adult [m]; ``Morphology()``'s default height."""

# Peak isometric joint torque of the reference adult (TORQUE_REFERENCE_MASS, TORQUE_REFERENCE_HEIGHT) [N·m]
# (Anderson et al. 2007, rounded); scaled by strength_scale.
_NOMINAL_TORQUE = {
    "lumbar": 300.0,
    "thorax": 250.0,
    "neck": 60.0,
    "shoulder": 110.0,
    "elbow": 80.0,
    "hip": 280.0,
    "knee": 260.0,
    "ankle": 200.0,
}


def _torque_group(dof_name: str) -> str:
    return dof_name.split("_", maxsplit=1)[0]


@dataclass(frozen=True)
class SegmentShape:
    """One collision shape of a body, in the body frame."""

    kind: str
    """``"box"``, ``"capsule"`` (axis along body Z) or ``"sphere"``."""
    center: tuple[float, float, float]
    """Shape centre in the body frame [m]."""
    size: tuple[float, float, float]
    """Box half extents, or (radius, half_height, 0) for a capsule, or (radius, 0, 0) for a sphere [m]."""
    density: float
    """Density giving the segment its table mass [kg/m^3]."""

    @property
    def volume(self) -> float:
        """Shape volume [m^3]."""
        return _shape_volume(self.kind, self.size)


def _shape_volume(kind: str, size) -> float:
    if kind == "box":
        return 8.0 * size[0] * size[1] * size[2]
    if kind == "capsule":
        r, hh = size[0], size[1]
        return math.pi * r * r * (2.0 * hh) + 4.0 / 3.0 * math.pi * r**3
    return 4.0 / 3.0 * math.pi * size[0] ** 3


@dataclass(frozen=True)
class CharacterLayout:
    """Geometry, joints and actuation of one character, computed from a :class:`Morphology`."""

    morphology: Morphology
    body_origin: np.ndarray
    """Rest-pose body frame origins (proximal joints) in the character frame [m], shape (body_count, 3)."""
    body_mass: np.ndarray
    """Segment masses [kg], shape (body_count,)."""
    shapes: tuple[SegmentShape, ...]
    """One collision shape per body, in body order."""
    dof_axis: np.ndarray
    """Joint axes in the parent (= character) frame, shape (dof_count, 3)."""
    dof_lower: np.ndarray
    """Lower joint limits [rad], shape (dof_count,)."""
    dof_upper: np.ndarray
    """Upper joint limits [rad], shape (dof_count,)."""
    dof_torque_limit: np.ndarray
    """Peak joint torque [N·m], shape (dof_count,): nominal human strength × :func:`strength_scale`."""
    dof_inertia: np.ndarray
    """Effective inertia the DoF drives [kg·m^2], shape (dof_count,): the larger of the subtree below the
    joint and the rest of the body above it, about the joint axis in the rest pose. PD gains scale with it."""
    dof_inertia_light: np.ndarray
    """The smaller of the two inertias above [kg·m^2], shape (dof_count,): what a free limb swings, which
    bounds the stiffness an explicit PD servo can use at a given dt."""
    stand_pelvis_height: float
    """Pelvis origin (hip-joint centre) height in the rest pose [m]."""
    limb_lengths: dict = field(default_factory=dict)
    """Segment lengths [m]: thigh, shin, upper_arm, forearm (to the palm), foot, ankle_height."""

    @property
    def body_count(self) -> int:
        return len(BODY_NAMES)

    @property
    def dof_count(self) -> int:
        return len(DOF_NAMES)

    @property
    def total_mass(self) -> float:
        return float(self.body_mass.sum())

    def body_index(self, name: str) -> int:
        return BODY_NAMES.index(name)

    def dof_index(self, name: str) -> int:
        return DOF_NAMES.index(name)

    def standing_height(self) -> float:
        """Crown height of the rest pose [m], measured from the shapes (not from the request)."""
        top = -np.inf
        bottom = np.inf
        for origin, shape in zip(self.body_origin, self.shapes, strict=True):
            c = origin + np.asarray(shape.center)
            if shape.kind == "box":
                ext = shape.size[2]
            elif shape.kind == "capsule":
                ext = shape.size[0] + shape.size[1]
            else:
                ext = shape.size[0]
            top = max(top, c[2] + ext)
            bottom = min(bottom, c[2] - ext)
        return float(top - bottom)


def strength_scale(morph: Morphology) -> float:
    """Torque limits relative to the nominal 75 kg, 1.75 m adult's [1].

    mass/75 kg × max(height/1.75 m, 1) × strength. The torque that holds a body's weight up at a joint is its
    weight times a lever that grows with its height, so a body taller than nominal gets limits in proportion to
    mass × height (the usual normalisation of joint moments): a tall body can do what a nominal one does, in the
    same poses. A shorter one keeps the mass-scaled limits, which leaves it relatively stronger: scaled down by
    height as well, short bodies failed more in the tuck and phase 1, whose rise speed, hand offsets and pelvis
    leads are in metres (fallen, benchmarks/README session 16: 0.8–0.9× heights 54/76 stood against 66/76).
    """
    return (morph.mass / TORQUE_REFERENCE_MASS) * max(morph.height / TORQUE_REFERENCE_HEIGHT, 1.0) * morph.strength


def character_layout(morph: Morphology) -> CharacterLayout:
    """Computes a character's rest geometry, mass distribution and actuation from its morphology."""
    H, M, g = morph.height, morph.mass, morph.girth_scale
    # Vertical stack [fraction of H]: ankle height, shank, thigh, hip->shoulder, shoulder->crown.
    stack = np.array([0.039, 0.246 * morph.leg_scale, 0.245 * morph.leg_scale, 0.288 * morph.torso_scale, 0.182])
    stack = stack / stack.sum() * H
    ankle_h, shin_len, thigh_len, trunk_len, head_len = stack
    upper_arm_len = 0.186 * H * morph.arm_scale
    forearm_len = 0.254 * H * morph.arm_scale  # forearm + hand (to the fingertips)
    foot_len = 0.152 * H
    foot_hw = 0.0275 * H

    hip_z = ankle_h + shin_len + thigh_len
    hip_y = 0.05 * H
    lumbar_z = hip_z + 0.30 * trunk_len
    thorax_z = lumbar_z + 0.30 * trunk_len
    shoulder_level = hip_z + trunk_len
    neck_z = shoulder_level
    shoulder_z = shoulder_level - 0.025 * H
    chest_hy = 0.095 * H * min(g, 1.25)
    r_upper_arm = 0.025 * H * g
    r_forearm = 0.02 * H * g
    shoulder_y = chest_hy + r_upper_arm + 0.006 * H
    r_thigh = 0.037 * H * g
    r_shin = 0.028 * H * g
    r_head = 0.062 * H

    origin = {
        "pelvis": (0.0, 0.0, hip_z),
        "abdomen": (0.0, 0.0, lumbar_z),
        "chest": (0.0, 0.0, thorax_z),
        "head": (0.0, 0.0, neck_z),
        "upper_arm_l": (0.0, shoulder_y, shoulder_z),
        "forearm_l": (0.0, shoulder_y, shoulder_z - upper_arm_len),
        "upper_arm_r": (0.0, -shoulder_y, shoulder_z),
        "forearm_r": (0.0, -shoulder_y, shoulder_z - upper_arm_len),
        "thigh_l": (0.0, hip_y, hip_z),
        "shin_l": (0.0, hip_y, hip_z - thigh_len),
        "foot_l": (0.0, hip_y, ankle_h),
        "thigh_r": (0.0, -hip_y, hip_z),
        "shin_r": (0.0, -hip_y, hip_z - thigh_len),
        "foot_r": (0.0, -hip_y, ankle_h),
    }

    def capsule_down(length: float, radius: float) -> tuple[str, tuple, tuple]:
        # A capsule hanging from the joint whose caps end flush with both joint centres.
        half = max(0.5 * length - radius, 0.05 * length)
        return "capsule", (0.0, 0.0, -0.5 * length), (radius, half, 0.0)

    pelvis_hz = 0.5 * (lumbar_z - hip_z) + 0.02 * H
    geometry = {
        "pelvis": (
            "box",
            (0.0, 0.0, 0.5 * (lumbar_z - hip_z) - 0.02 * H),
            (0.06 * H * g, 0.085 * H * min(g, 1.3), pelvis_hz),
        ),
        "abdomen": (
            "box",
            (0.0, 0.0, 0.5 * (thorax_z - lumbar_z)),
            (0.055 * H * g, 0.08 * H * min(g, 1.3), 0.5 * (thorax_z - lumbar_z)),
        ),
        "chest": (
            "box",
            (0.0, 0.0, 0.5 * (shoulder_level - thorax_z)),
            (0.065 * H * g, chest_hy, 0.5 * (shoulder_level - thorax_z)),
        ),
        "head": ("sphere", (0.01 * H, 0.0, head_len - r_head), (r_head, 0.0, 0.0)),
        "upper_arm_l": capsule_down(upper_arm_len, r_upper_arm),
        "forearm_l": capsule_down(forearm_len, r_forearm),
        "upper_arm_r": capsule_down(upper_arm_len, r_upper_arm),
        "forearm_r": capsule_down(forearm_len, r_forearm),
        "thigh_l": capsule_down(thigh_len, r_thigh),
        "shin_l": capsule_down(shin_len, r_shin),
        "foot_l": ("box", (0.25 * foot_len, 0.0, -0.5 * ankle_h), (0.5 * foot_len, foot_hw, 0.5 * ankle_h)),
        "thigh_r": capsule_down(thigh_len, r_thigh),
        "shin_r": capsule_down(shin_len, r_shin),
        "foot_r": ("box", (0.25 * foot_len, 0.0, -0.5 * ankle_h), (0.5 * foot_len, foot_hw, 0.5 * ankle_h)),
    }

    body_mass = np.array([_MASS_FRACTION[n.rsplit("_", 1)[0] if n[-2:] in ("_l", "_r") else n] * M for n in BODY_NAMES])
    shapes = []
    for name, m in zip(BODY_NAMES, body_mass, strict=True):
        kind, center, size = geometry[name]
        shapes.append(SegmentShape(kind, center, size, float(m / _shape_volume(kind, size))))

    body_origin = np.array([origin[n] for n in BODY_NAMES], dtype=np.float64)
    dofs = [(b, *d) for b in BODY_NAMES[1:] for d in _JOINTS[b]]
    dof_axis = np.array([d[2] for d in dofs], dtype=np.float64)
    dof_lower = np.array([d[3] for d in dofs])
    dof_upper = np.array([d[4] for d in dofs])
    dof_torque = np.array([_NOMINAL_TORQUE[_torque_group(d[1])] for d in dofs]) * strength_scale(morph)

    # Effective inertia about each DoF axis through its joint: point masses at shape centres plus shape
    # inertia would be exact; the point-mass sum with a radius-of-gyration term is ample for gain scaling.
    centers = body_origin + np.array([s.center for s in shapes])
    subtree = {n: {n} for n in BODY_NAMES}
    for n in reversed(BODY_NAMES):
        p = _PARENT[n]
        if p is not None:
            subtree[p] |= subtree[n]
    dof_inertia = []
    dof_inertia_light = []
    for body, _, axis, _, _ in dofs:
        joint = np.asarray(origin[body])
        a = np.asarray(axis, dtype=np.float64)
        below = below_I = 0.0
        above_I = 0.0
        for i, n in enumerate(BODY_NAMES):
            r = centers[i] - joint
            d2 = float(np.dot(r, r) - np.dot(r, a) ** 2)
            inertia = body_mass[i] * (d2 + 0.004 * H * H)
            if n in subtree[body]:
                below_I += inertia
                below += body_mass[i]
            else:
                above_I += inertia
        dof_inertia.append(max(below_I, above_I))
        dof_inertia_light.append(min(below_I, above_I))

    return CharacterLayout(
        morphology=morph,
        body_origin=body_origin,
        body_mass=body_mass,
        shapes=tuple(shapes),
        dof_axis=dof_axis,
        dof_lower=dof_lower,
        dof_upper=dof_upper,
        dof_torque_limit=dof_torque,
        dof_inertia=np.array(dof_inertia),
        dof_inertia_light=np.array(dof_inertia_light),
        stand_pelvis_height=float(hip_z),
        limb_lengths={
            "thigh": float(thigh_len),
            "shin": float(shin_len),
            "upper_arm": float(upper_arm_len),
            "forearm": float(forearm_len),
            "foot": float(foot_len),
            "ankle_height": float(ankle_h),
            "hip_y": float(hip_y),
            "shoulder_y": float(shoulder_y),
            "shoulder_z": float(shoulder_z),
        },
    )


def body_parent_index() -> list[int]:
    """Parent body index per body (-1 for the root)."""
    return [-1 if _PARENT[n] is None else BODY_NAMES.index(_PARENT[n]) for n in BODY_NAMES]


def dof_body_index() -> list[int]:
    """Body index whose inbound joint owns each actuated DoF."""
    return [BODY_NAMES.index(b) for b in BODY_NAMES[1:] for _ in _JOINTS[b]]
