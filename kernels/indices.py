"""Column and index enums of the controller's arrays, generated from the Python tables that define them.

Each enum is an ``IntEnum`` built from one source (``crowdrise.humanoid``'s name tuples, ``METRIC_NAMES``,
``STYLE_NAMES``), so the kernels and the host never keep a hand-copied mirror. Warp kernels index with them
directly (``joint_q[Dof.KNEE_L]``).
"""

from __future__ import annotations

from enum import IntEnum

from ..humanoid import BODY_NAMES, DOF_NAMES, LIMB_LENGTH_NAMES
from ..model import METRIC_NAMES, STYLE_NAMES


def _enum(name: str, names) -> type[IntEnum]:
    return IntEnum(name, {n.upper(): i for i, n in enumerate(names)})


Body = _enum("Body", BODY_NAMES)
"""Body index within a character (``crowdrise.humanoid.BODY_NAMES``)."""
Dof = _enum("Dof", DOF_NAMES)
"""Actuated DoF index within a character (``crowdrise.humanoid.DOF_NAMES``)."""
Limb = _enum("Limb", LIMB_LENGTH_NAMES)
"""Column of ``CrowdModel.character_limb_length`` (``crowdrise.humanoid.LIMB_LENGTH_NAMES``)."""
Metric = _enum("Metric", METRIC_NAMES)
"""Column of ``CrowdState.metrics`` (``crowdrise.model.METRIC_NAMES``)."""
Style = _enum("Style", STYLE_NAMES)
"""Column of ``CrowdModel.style`` (``crowdrise.model.STYLE_NAMES``)."""

METRIC_COUNT = len(METRIC_NAMES)

ARM_DOFS = Dof.SHOULDER_FLEX_R - Dof.SHOULDER_FLEX_L
"""DoFs per arm: the right arm's DoF k is the left arm's k + ARM_DOFS."""
LEG_DOFS = Dof.HIP_FLEX_R - Dof.HIP_FLEX_L
"""DoFs per leg: the right leg's DoF k is the left leg's k + LEG_DOFS."""
LEG_BODIES = Body.THIGH_R - Body.THIGH_L
"""Bodies per leg (thigh, shin, foot)."""
ARM_BODIES = Body.UPPER_ARM_R - Body.UPPER_ARM_L
"""Bodies per arm (upper arm, forearm)."""


class LimbMode(IntEnum):
    """What a limb of the rise model does (``RiseMemory.limb_mode``). Limb order: hand_l, hand_r, foot_l, foot_r."""

    FREE = 0
    SWING = 1
    PLANTED = 2
    """A support: its contact target is where it bears on the ground."""
