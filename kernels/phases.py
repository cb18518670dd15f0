"""Phase predicates of the state machine on the device (``crowdrise.RisePhase`` is the one source of values)."""

from __future__ import annotations

import warp as wp

from ..phases import RisePhase

wp.set_module_options({"enable_backward": False})


@wp.func
def in_phase0(p: int):
    """1 for the paper's phase 0: the roll, its landing, the push-up and the tuck."""
    return int(p == RisePhase.ROLLING or p == RisePhase.ROLL_LANDING or p == RisePhase.PUSH_UP or p == RisePhase.TUCK)


@wp.func
def in_rise(p: int):
    """1 while the rise controller drives the body (the paper's phases 0, 1 and 2)."""
    return int(in_phase0(p) == 1 or p == RisePhase.CRAWLING or p == RisePhase.LIFTING)


@wp.func
def on_feet(p: int):
    """1 for a character standing (STANDING or RISEN)."""
    return int(p == RisePhase.STANDING or p == RisePhase.RISEN)


@wp.func
def same_stage(a: int, b: int):
    """1 if two phases are the same stage of the rise for knock-over purposes (phase 0's sub-phases are one)."""
    return int(a == b or (in_phase0(a) == 1 and in_phase0(b) == 1))
