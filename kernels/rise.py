"""``@wp.func`` building blocks of the rise controller (Kenwright, *Real-Time Character Rise Motions*).

- the low-dimensional model (§4.1–4.2): a point mass at the hip midpoint with mass-less telescopic arms
  and legs, solved per tick with a fixed number of projection iterations (primary constraints projected
  last, so they win over the secondary goal);
- Bézier swing trajectories for hands and feet (§4.3);
- analytic two-link IK with a swivel (pole) direction for knees and elbows (§5), decomposed into the
  character's D6 joint coordinates (intrinsic rotations about the joint axes, in axis order).
"""

from __future__ import annotations

import warp as wp


@wp.func
def bezier(p0: wp.vec3, p3: wp.vec3, lift: float, t: float):
    """Cubic Bézier from ``p0`` to ``p3`` whose inner control points are lifted by ``lift`` [m]."""
    up = wp.vec3(0.0, 0.0, lift)
    p1 = p0 + up
    p2 = p3 + up
    s = 1.0 - t
    return s * s * s * p0 + 3.0 * s * s * t * p1 + 3.0 * s * t * t * p2 + t * t * t * p3


@wp.func
def smoothstep(t: float):
    x = wp.clamp(t, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


@wp.func
def project_shell(c: wp.vec3, anchor: wp.vec3, lo: float, hi: float):
    """Moves ``c`` radially so that its distance to ``anchor`` lies in [lo, hi] (a telescopic limb)."""
    d = c - anchor
    n = wp.length(d)
    if n < 1.0e-6:
        return anchor + wp.vec3(0.0, 0.0, lo)
    if n > hi:
        return anchor + d * (hi / n)
    if n < lo:
        return anchor + d * (lo / n)
    return c


@wp.func
def trunk_rotation(heading: wp.vec3, pitch: float):
    """Pelvis orientation with its long axis pitched ``pitch`` [rad] from vertical toward ``heading``,
    belly facing down-forward (a prone body has pitch π/2)."""
    z = wp.vec3(0.0, 0.0, 1.0)
    Z = wp.sin(pitch) * heading + wp.cos(pitch) * z
    X = wp.cos(pitch) * heading - wp.sin(pitch) * z
    Y = wp.cross(Z, X)
    return wp.quat_from_matrix(wp.matrix_from_cols(X, Y, Z))


@wp.func
def rot_y(a: float):
    c = wp.cos(a)
    s = wp.sin(a)
    return wp.mat33(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)


@wp.func
def rot_x(a: float):
    c = wp.cos(a)
    s = wp.sin(a)
    return wp.mat33(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)


@wp.func
def rot_z(a: float):
    c = wp.cos(a)
    s = wp.sin(a)
    return wp.mat33(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


@wp.func
def limb_ik(
    root: wp.vec3,
    target: wp.vec3,
    l1: float,
    l2: float,
    parent: wp.quat,
    pole: wp.vec3,
    side: float,
    bend_forward: float,
):
    """Two-link IK for a 3-DoF proximal joint (axes -Y, side·X, side·Z) and a hinge.

    The middle joint (knee or elbow) lies in the plane of root, target and ``pole``, displaced toward the
    pole (the swivel plane). ``bend_forward`` is +1 when the hinge swings the distal segment toward +X of
    the proximal one (elbow) and -1 toward -X (knee).

    Returns:
        (flex, abduct, rotation, hinge) joint angles [rad] and the world direction of the distal segment.
    """
    D = target - root
    n = wp.length(D)
    lo = wp.abs(l1 - l2) + 1.0e-3
    hi = (l1 + l2) * 0.999
    dist = wp.clamp(n, lo, hi)
    axis = wp.vec3(0.0, 0.0, -1.0)
    if n > 1.0e-6:
        axis = D / n
    p = pole - wp.dot(pole, axis) * axis
    pn = wp.length(p)
    if pn < 1.0e-5:
        p = wp.quat_rotate(parent, wp.vec3(1.0, 0.0, 0.0))
        p = p - wp.dot(p, axis) * axis
        pn = wp.length(p) + 1.0e-6
    p = p / pn
    cos_a = wp.clamp((l1 * l1 + dist * dist - l2 * l2) / (2.0 * l1 * dist), -1.0, 1.0)
    sin_a = wp.sqrt(1.0 - cos_a * cos_a)
    upper = cos_a * axis + sin_a * p
    mid = root + l1 * upper
    lower = wp.normalize(root + dist * axis - mid)
    hinge = wp.acos(wp.clamp(wp.dot(upper, lower), -1.0, 1.0))

    d = wp.quat_rotate_inv(parent, upper)
    abduct = side * wp.asin(wp.clamp(d[1], -1.0, 1.0))
    flex = wp.atan2(d[0], -d[2])
    R01 = rot_y(-flex) * rot_x(side * abduct)
    s = wp.transpose(R01) * wp.quat_rotate_inv(parent, lower)
    rotation = float(0.0)
    sxy = wp.sqrt(s[0] * s[0] + s[1] * s[1])
    if sxy > 0.05:
        rotation = side * wp.atan2(bend_forward * s[1], bend_forward * s[0])
        # a nearly straight limb defines no swivel: fade the rotation out
        rotation = rotation * wp.min(1.0, (sxy - 0.05) / 0.2)
    return flex, abduct, rotation, hinge, lower


@wp.func
def ankle_angles(shin: wp.quat, foot: wp.quat, side: float):
    """Ankle (flex, invert, abduct) angles [rad] that orient the foot as ``foot`` given the shin's pose."""
    f = wp.quat_rotate_inv(shin, wp.quat_rotate(foot, wp.vec3(1.0, 0.0, 0.0)))
    u = wp.quat_rotate_inv(shin, wp.quat_rotate(foot, wp.vec3(0.0, 0.0, 1.0)))
    flex = wp.atan2(f[2], f[0])
    abduct = side * wp.asin(wp.clamp(f[1], -1.0, 1.0))
    invert = -side * wp.asin(wp.clamp(u[1], -1.0, 1.0))
    return flex, invert, abduct


@wp.func
def flat_foot(heading: wp.vec3):
    """Foot orientation flat on the ground, toes along ``heading``."""
    z = wp.vec3(0.0, 0.0, 1.0)
    y = wp.cross(z, heading)
    return wp.quat_from_matrix(wp.matrix_from_cols(heading, y, z))
