"""crowdrise: GPU-parallel crowds of physically simulated humanoids that fall and get back up.

Implements Ben Kenwright's *Real-Time Character Rise Motions* for many characters at once on Warp and newton.
"""

from .builder import CrowdBuilder
from .config import DetectionConfig, DriveConfig, PhysicsConfig, RiseStyle
from .humanoid import BODY_NAMES, DOF_NAMES, Morphology, character_layout
from .model import METRIC_NAMES, CrowdControl, CrowdModel, CrowdState, EventKind
from .phases import PAPER_PHASE, RisePhase, phase_group, phase_label
from .rise_params import RISE_PARAMETERS, RiseParam, RiseParams, RiseParamSet, load_rise_params
from .simulator import CrowdSimulator

__version__ = "0.1.0"

__all__ = [
    "BODY_NAMES",
    "DOF_NAMES",
    "METRIC_NAMES",
    "PAPER_PHASE",
    "RISE_PARAMETERS",
    "CrowdBuilder",
    "CrowdControl",
    "CrowdModel",
    "CrowdSimulator",
    "CrowdState",
    "DetectionConfig",
    "DriveConfig",
    "EventKind",
    "Morphology",
    "PhysicsConfig",
    "RiseParam",
    "RiseParamSet",
    "RiseParams",
    "RisePhase",
    "RiseStyle",
    "character_layout",
    "load_rise_params",
    "phase_group",
    "phase_label",
]
