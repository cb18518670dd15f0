"""Building blocks of the rise controller, checked against closed forms and newton's own kinematics."""

from __future__ import annotations

import newton
import numpy as np
import pytest
import warp as wp

import crowdrise as cr
from crowdrise.kernels.common import hull_distance, mat82
from crowdrise.kernels.rise import bezier, limb_ik, project_shell, trunk_rotation
from crowdrise.measure import quat_matrix


@wp.kernel
def _ik_kernel(
    root: wp.array[wp.vec3],
    target: wp.array[wp.vec3],
    pole: wp.array[wp.vec3],
    pitch: float,
    side: float,
    bend: float,
    l1: float,
    l2: float,
    out: wp.array[wp.vec4],
):
    i = wp.tid()
    q = trunk_rotation(wp.vec3(1.0, 0.0, 0.0), pitch)
    flex, abduct, rot, hinge, _d = limb_ik(root[i], target[i], l1, l2, q, pole[i], side, bend)
    out[i] = wp.vec4(flex, abduct, rot, hinge)


@pytest.fixture(scope="module")
def one():
    builder = cr.CrowdBuilder()
    builder.add_character()
    return builder.finalize(device="cpu")


LIMBS = {
    # name: (root body, tip body, side, bend, dof names, pole, l2 key)
    "arm_l": (4, 5, 1.0, 1.0, ("shoulder_flex_l", "shoulder_abduct_l", "shoulder_rot_l", "elbow_l"), (-1, 0, 0)),
    "arm_r": (6, 7, -1.0, 1.0, ("shoulder_flex_r", "shoulder_abduct_r", "shoulder_rot_r", "elbow_r"), (-1, 0, 0)),
    "leg_l": (8, 10, 1.0, -1.0, ("hip_flex_l", "hip_abduct_l", "hip_rot_l", "knee_l"), (1, 0, 0)),
    "leg_r": (11, 13, -1.0, -1.0, ("hip_flex_r", "hip_abduct_r", "hip_rot_r", "knee_r"), (1, 0, 0)),
}


@pytest.mark.parametrize("limb", sorted(LIMBS))
def test_two_link_ik_reaches_target_through_newton_fk(one, limb):
    """Angles from the analytic IK, put through newton's forward kinematics of the D6 joints, place the
    hand (palm point) or ankle on the target within 1 mm; the middle joint bends toward the pole."""
    root_b, tip_b, side, bend, names, pole = LIMBS[limb]
    lay = one.layouts[0]
    L = lay.limb_lengths
    arm = limb.startswith("arm")
    l1 = L["upper_arm"] if arm else L["thigh"]
    reach = L["forearm"] - lay.shapes[5].size[0]
    l2 = reach if arm else L["shin"]
    q0 = one.physics.joint_q.numpy()
    rest = one.physics.state()
    newton.eval_fk(one.physics, one.physics.joint_q, one.physics.joint_qd, rest)
    root = rest.body_q.numpy()[root_b, :3].astype(np.float64)  # the spawned rest pose (on the collision skin)
    rng = np.random.default_rng(3)
    targets = []
    for _ in range(6):
        d = rng.normal(size=3)
        d[0] = abs(d[0]) if arm else d[0]
        d[2] = -abs(d[2]) - 0.5  # below the joint, where the joint limits allow a solution
        d[1] = side * abs(d[1]) * 0.3
        d /= np.linalg.norm(d)
        targets.append(root + d * rng.uniform(0.55, 0.95) * (l1 + l2))
    n = len(targets)
    out = wp.zeros(n, dtype=wp.vec4)
    wp.launch(
        _ik_kernel,
        n,
        inputs=[
            wp.array([root] * n, dtype=wp.vec3),
            wp.array(targets, dtype=wp.vec3),
            wp.array([pole] * n, dtype=wp.vec3),
            0.0,
            side,
            bend,
            l1,
            l2,
            out,
        ],
    )
    angles = out.numpy()
    for t, ang in zip(targets, angles, strict=True):
        q = q0.copy()
        for name, a in zip(names, ang, strict=True):
            q[7 + cr.DOF_NAMES.index(name)] = a
        state = one.physics.state()
        newton.eval_fk(one.physics, wp.array(q, dtype=float), one.physics.joint_qd, state)
        bq = state.body_q.numpy()
        tip = bq[tip_b, :3] + (quat_matrix(bq[tip_b, 3:]) @ np.array([0.0, 0.0, -reach]) if arm else 0.0)
        assert np.linalg.norm(tip - t) < 1e-3, (limb, np.degrees(ang))
        mid = bq[root_b + 1, :3]
        line = (t - root) / np.linalg.norm(t - root)
        off = (mid - root) - np.dot(mid - root, line) * line
        assert np.dot(off, pole) > 0.0, "the knee / elbow points toward the pole"


@wp.kernel
def _hull_kernel(points: wp.array2d[float], counts: wp.array[int], query: wp.array[wp.vec2], out: wp.array[float]):
    i = wp.tid()
    m = mat82()
    for k in range(counts[i]):
        m[k, 0] = points[i, 2 * k]
        m[k, 1] = points[i, 2 * k + 1]
    out[i] = hull_distance(m, counts[i], query[i][0], query[i][1])


def test_support_polygon_distance():
    """Signed distance to the convex hull of the contact points: a unit square with interior clutter."""
    square = [(0, 0), (1, 0), (1, 1), (0, 1), (0.5, 0.5), (0.2, 0.7)]
    cases = [((0.5, 0.5), -0.5), ((0.9, 0.5), -0.1), ((1.3, 0.5), 0.3), ((0.5, -0.25), 0.25)]
    flat = np.zeros((len(cases), 24))
    for i in range(len(cases)):
        flat[i, : 2 * len(square)] = np.array(square).ravel()
    out = wp.zeros(len(cases), dtype=float)
    wp.launch(
        _hull_kernel,
        len(cases),
        inputs=[
            wp.array(flat, dtype=float),
            wp.array([len(square)] * len(cases), dtype=int),
            wp.array([c[0] for c in cases], dtype=wp.vec2),
            out,
        ],
    )
    np.testing.assert_allclose(out.numpy(), [c[1] for c in cases], atol=1e-5)


@wp.kernel
def _misc_kernel(out: wp.array[wp.vec3]):
    a = wp.vec3(0.0, 0.0, 0.0)
    b = wp.vec3(1.0, 0.0, 0.0)
    out[0] = bezier(a, b, 0.2, 0.0)
    out[1] = bezier(a, b, 0.2, 1.0)
    out[2] = bezier(a, b, 0.2, 0.5)
    anchor = wp.vec3(0.0, 0.0, 0.0)
    out[3] = project_shell(wp.vec3(2.0, 0.0, 0.0), anchor, 0.5, 1.0)
    out[4] = project_shell(wp.vec3(0.0, 0.1, 0.0), anchor, 0.5, 1.0)
    out[5] = project_shell(wp.vec3(0.0, 0.0, 0.7), anchor, 0.5, 1.0)


def test_bezier_and_telescopic_limbs():
    """Swing curves start and end on the contacts and peak at 3/4 of the lift; a telescopic limb clamps the
    point mass onto its [min, max] shell and leaves it alone inside."""
    out = wp.zeros(6, dtype=wp.vec3)
    wp.launch(_misc_kernel, 1, inputs=[out])
    o = out.numpy()
    np.testing.assert_allclose(o[0], [0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(o[1], [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(o[2], [0.5, 0, 0.15], atol=1e-6)  # 3 s t (s + t) lift at t = 1/2
    np.testing.assert_allclose(o[3], [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(o[4], [0, 0.5, 0], atol=1e-6)
    np.testing.assert_allclose(o[5], [0, 0, 0.7], atol=1e-6)


def test_experimental_rise_runs_on_the_device():
    """Smoke test of the (experimental, off by default) rise state machine: a prone and a supine character
    leave RESTING for the rise phases, attempts are counted, every value stays finite, nobody is quarantined,
    and the controller still writes no body forces (checked by the physics tests for the same kernel)."""
    builder = cr.CrowdBuilder(seed=1, rise=True)
    builder.add_character(drop_height=0.05, lying="prone", seed=2)
    builder.add_character(position=(3.0, 0.0), drop_height=0.05, lying="supine", seed=2)
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    seen = set()
    hands_planted = False
    for _ in range(int(3.5 * 60)):
        sim.step_frame()
        seen.update(int(p) for p in sim.phases())
        hands_planted |= bool((sim.state.rise.limb_mode.numpy()[0, :2] == 2).all())
    assert cr.RisePhase.ROLLING in seen
    assert hands_planted  # the prone one swings its hands beside its chest and plants them (phase 0)
    assert cr.RisePhase.QUARANTINED not in seen
    assert np.isfinite(sim.body_transforms()).all()
    m = sim.metrics()
    assert (m["attempts"] >= 1).all()
    assert (m["rise_time"] > 0.5).all()
