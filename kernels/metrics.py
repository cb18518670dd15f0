"""Per-character metrics of the rise: rise and balanced time, support slip, peak torque and limit time."""

from __future__ import annotations

import warp as wp

from ..phases import RisePhase
from ..rise_params import RiseParam as RP
from .common import BODY_COUNT, FOOT_L, horizontal
from .indices import LEG_BODIES, LimbMode, Metric
from .measure import Measurement, palm_tip
from .types import CharacterModel, RiseWork

wp.set_module_options({"enable_backward": False})


@wp.func
def support_slip(
    c: int,
    mdl: CharacterModel,
    mem: RiseWork,
    m: Measurement,
    body_q: wp.array[wp.transform],
    new_phase: int,
    rising: int,
    metrics_out: wp.array2d[float],
):
    """Support slip: for each interval in which a limb is a support, the farthest its contact point (palm, sole
    centre) drifts on the ground plane from where it was planted; the metric sums the intervals.

    The roll and its landing have no supports (their limb modes are left from the last attempt); in the push-up
    the knees bear and the feet drag behind them, and in the tuck the feet swing forward under the body until
    they come down: only then are they supports.
    """
    p = mdl.params
    base = c * BODY_COUNT
    hands_bear = int(rising)
    feet_bear = int(rising)
    if new_phase == RisePhase.ROLLING or new_phase == RisePhase.ROLL_LANDING:
        hands_bear = 0
    feet_down = p[c, RP.TUCK_T0] + p[c, RP.TUCK_GAP] + 2.0 * p[c, RP.TUCK_SWING]
    if (
        new_phase == RisePhase.ROLLING
        or new_phase == RisePhase.ROLL_LANDING
        or new_phase == RisePhase.PUSH_UP
        or (new_phase == RisePhase.TUCK and mem.tuck_clock[c] < feet_down)
    ):
        feet_bear = 0
    for i in range(4):
        bears = hands_bear
        if i >= 2:
            bears = feet_bear
        if bears == 1 and mem.limb_mode[c, i] == LimbMode.PLANTED:
            point = palm_tip(m, i % 2)
            if i >= 2:
                foot = FOOT_L + LEG_BODIES * (i - 2)
                sole = mdl.body_shape_offset[c, foot] - wp.vec3(0.0, 0.0, mdl.body_half_extent[c, foot][2])
                point = wp.transform_point(body_q[base + foot], sole)
            drift = float(0.0)
            if mem.slip[c, i] < 0.0:
                mem.slip_anchor[c, i] = point
            else:
                drift = wp.length(horizontal(point - mem.slip_anchor[c, i]))
            if drift > mem.slip[c, i]:
                metrics_out[c, Metric.SUPPORT_SLIP] = (
                    metrics_out[c, Metric.SUPPORT_SLIP] + drift - wp.max(mem.slip[c, i], 0.0)
                )
                mem.slip[c, i] = drift
        else:
            mem.slip[c, i] = -1.0
