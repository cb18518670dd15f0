"""Warp kernels of crowdrise (installed as ``crowdrise.kernels``). Import the launchers, not the kernels."""

from .perturb import apply_events
from .state_machine import update_characters

__all__ = ["apply_events", "update_characters"]
