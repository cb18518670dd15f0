"""Warp kernels of crowdrise (installed as ``crowdrise.kernels``). Import the launchers, not the kernels.

One module per concern: ``measure`` (a character's CoM, tilt, supports), ``transitions`` (fall, rest, start of
a rise), one module per rise phase (``phase_roll``, ``phase_push_up``, ``phase_tuck``, ``phase_crawl``,
``phase_lift``), ``mapping`` (model → joint targets by IK), ``support`` (Jacobian-transpose weight support),
``standing``, ``servo`` (PD), ``metrics``; ``rise_step`` composes the phases and ``controller`` is the fused
per-character launch.
"""

from .controller import update_characters
from .perturb import apply_events, freeze_quarantined

__all__ = ["apply_events", "freeze_quarantined", "update_characters"]
