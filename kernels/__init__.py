"""Warp kernels of crowdrise (installed as ``crowdrise.kernels``). Import the launchers, not the kernels."""

from .perturb import apply_events, freeze_quarantined
from .state_machine import update_characters

__all__ = ["apply_events", "freeze_quarantined", "update_characters"]
