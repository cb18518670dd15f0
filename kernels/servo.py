"""The PD servo (§6): τ = kp (θ_d − θ) − kd θ'.

The spring part is applied as a joint torque in ``Control.joint_f``, scaled by a per-phase muscle tone and
clamped to the character's torque limit; the damping part is the solver's joint damping, integrated implicitly
so it is stable at any gain. Joint torques act equally and oppositely on the two bodies of a joint: they are
internal forces. Targets move at a bounded rate, so no phase switch snaps a joint (a snapped knee makes the
body hop).
"""

from __future__ import annotations

import warp as wp

from .common import COORD_COUNT, DOF_COUNT, QD_COUNT
from .types import CharacterModel, vec31

wp.set_module_options({"enable_backward": False})

LIMIT_SLACK = wp.constant(0.05)
"""A joint past its range by more than this counts as a limit violation [rad]."""
WRAP_SLACK = wp.constant(0.5)
"""A reading farther than this outside the range is taken the short way round [rad]."""


@wp.func
def joint_error(target: float, theta: float, lower: float, upper: float):
    """PD position error target − θ [rad] of a joint with range [lower, upper].

    The solver reconstructs a 3-DoF joint's angles from the bodies' relative rotation, wrapped to [−π, π): a
    shoulder pushed past 180° of flexion (its range ends at 160°) reads about −170°. The raw difference would
    then drive the arm the long way round, through the body, at full torque, and fling the body. A reading
    far outside the range is taken the short way round instead; readings in range are used as they are (the
    shoulder's range is wider than π, so a legitimate error can exceed π).
    """
    e = target - theta
    if theta < lower - WRAP_SLACK or theta > upper + WRAP_SLACK:
        if e > wp.pi:
            e -= 2.0 * wp.pi
        elif e < -wp.pi:
            e += 2.0 * wp.pi
    return e


@wp.func
def apply_pd(
    c: int,
    mdl: CharacterModel,
    desired: vec31,
    tone: float,
    feedforward: vec31,
    target_step: float,
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    joint_f: wp.array[float],
    dof_target: wp.array2d[float],
    dof_torque: wp.array2d[float],
):
    """Applies the saturated PD spring torques of character ``c``.

    Returns the peak active torque ratio |τ_spring| / τ_max, the peak total ratio |τ_spring − kd θ'| / τ_max (the
    damping part at the start of the step: the solver integrates it implicitly, so this is an estimate; it is not
    clamped) and 1 if any joint is past its limit by more than LIMIT_SLACK.
    """
    peak = float(0.0)
    peak_total = float(0.0)
    violated = float(0.0)
    for k in range(DOF_COUNT):
        qi = c * COORD_COUNT + 7 + k
        vi = c * QD_COUNT + 6 + k
        theta = joint_q[qi]
        lo = mdl.dof_lower[c, k]
        hi = mdl.dof_upper[c, k]
        if theta < lo - LIMIT_SLACK or theta > hi + LIMIT_SLACK:
            violated = 1.0
        prev = dof_target[c, k]
        d = wp.clamp(prev + wp.clamp(desired[k] - prev, -target_step, target_step), lo, hi)
        limit = mdl.dof_torque_limit[c, k]
        spring = wp.clamp(feedforward[k] + tone * mdl.dof_kp[c, k] * joint_error(d, theta, lo, hi), -limit, limit)
        joint_f[vi] = spring
        dof_target[c, k] = d
        total = spring - mdl.dof_kd[c, k] * joint_qd[vi]
        dof_torque[c, k] = total
        peak = wp.max(peak, wp.abs(spring) / wp.max(limit, 1.0e-6))
        peak_total = wp.max(peak_total, wp.abs(total) / wp.max(limit, 1.0e-6))
    return peak, peak_total, violated
