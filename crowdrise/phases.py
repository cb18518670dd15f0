"""The phases of the fall / rise state machine, and how they map onto the paper's phases."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["PAPER_PHASE", "RISE_PHASES", "STANDING_PHASES", "RisePhase", "phase_group", "phase_label"]


class RisePhase(IntEnum):
    """Per-character phase of the fall / rise state machine (``CrowdState.phase``).

    Every real sub-stage of the rise is a phase of its own; :data:`PAPER_PHASE` maps them onto Kenwright's
    phases 0, 1 and 2 and :func:`phase_group` onto the coarse groups reports count.
    """

    NONE = 0
    STANDING = 1
    """Upright; the standing balance controller holds the pose."""
    FALLING = 2
    """Fall detected; protective muscle tone while the body hits the ground."""
    SETTLING = 3
    """Down; waiting for linear and angular speeds to stay under the rest thresholds."""
    RESTING = 4
    """At rest on the ground (rest detection fired); the rise controller starts from here."""
    ROLLING = 5
    """Paper phase 0, roll: a supine or side-lying body rolls onto its front, led by its upper side."""
    CRAWLING = 6
    """Paper phase 1: shift the CoM toward the feet over a support triangle, swapping support hands."""
    LIFTING = 7
    """Paper phase 2: CoM over the feet; rise vertically until the legs are extended."""
    QUARANTINED = 8
    """Non-finite or exploding state detected; the character is frozen out and reported."""
    ROLL_LANDING = 9
    """Paper phase 0, roll landing: face down after the roll, braced against rolling on over, until calm."""
    PUSH_UP = 10
    """Paper phase 0, push-up: hands placed beside the shoulders, the arms push the chest up onto hands and knees."""
    TUCK = 11
    """Paper phase 0, tuck: from hands and knees the feet hop forward under the body into a crouch."""
    RISEN = 12
    """Stood up from phase 2: standing balance while the rise's weight support fades out."""


PAPER_PHASE: dict[RisePhase, int] = {
    RisePhase.ROLLING: 0,
    RisePhase.ROLL_LANDING: 0,
    RisePhase.PUSH_UP: 0,
    RisePhase.TUCK: 0,
    RisePhase.CRAWLING: 1,
    RisePhase.LIFTING: 2,
}
"""The paper's rise phase (0, 1, 2) of each rise sub-phase (for reports and USD)."""

RISE_PHASES = tuple(PAPER_PHASE)
"""Phases in which the rise controller drives the body."""

STANDING_PHASES = (RisePhase.STANDING, RisePhase.RISEN)
"""Phases of a character on its feet."""

_GROUP = {p: (RisePhase.ROLLING, RisePhase.CRAWLING, RisePhase.LIFTING)[k] for p, k in PAPER_PHASE.items()}
_GROUP[RisePhase.RISEN] = RisePhase.STANDING

_LABELS = {
    RisePhase.NONE: "none",
    RisePhase.STANDING: "standing",
    RisePhase.FALLING: "falling",
    RisePhase.SETTLING: "settling",
    RisePhase.RESTING: "resting",
    RisePhase.ROLLING: "phase 0: roll",
    RisePhase.ROLL_LANDING: "phase 0: roll landing",
    RisePhase.PUSH_UP: "phase 0: push-up",
    RisePhase.TUCK: "phase 0: tuck",
    RisePhase.CRAWLING: "phase 1: crawl",
    RisePhase.LIFTING: "phase 2: lift",
    RisePhase.RISEN: "standing (support fading)",
    RisePhase.QUARANTINED: "quarantined",
}


def phase_group(phase: int) -> int:
    """Coarse group of a phase: phase 0's sub-phases are ROLLING, RISEN is STANDING, the others are themselves."""
    return int(_GROUP.get(int(phase), int(phase)))


def phase_label(phase: int) -> str:
    """What a viewer calls a phase (previews, plots, summaries): the paper's phase and its sub-stage."""
    return _LABELS.get(int(phase), "none")
