"""Building blocks of the rise controller, checked against closed forms and newton's own kinematics."""

from __future__ import annotations

import newton
import numpy as np
import pytest
import warp as wp

import crowdrise as cr
from crowdrise.kernels.common import hull_distance, mat82
from crowdrise.kernels.rise import bezier, limb_ik, project_shell, trunk_rotation
from crowdrise.kernels.servo import joint_error
from crowdrise.kernels.support import support_torques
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


@wp.kernel
def _support_kernel(
    body_q: wp.array[wp.transform],
    body_com: wp.array[wp.vec3],
    body_mass: wp.array2d[float],
    joint_X_p: wp.array[wp.transform],
    joint_axis: wp.array[wp.vec3],
    joint_q: wp.array[float],
    com: wp.vec3,
    force: wp.vec3,
    weight: wp.vec4,
    out: wp.array[float],
):
    tau = support_torques(
        0, body_q, body_com, body_mass, joint_X_p, joint_axis, joint_q, 9.81, com, force, weight, wp.vec2(0.0, 0.0)
    )
    for k in range(31):
        out[k] = tau[k]


def test_gravity_compensation_is_the_gradient_of_potential_energy():
    """Jacobian-transpose gravity compensation of limbs the body carries equals ∂V/∂q of their potential
    energy V = Σ m g z (finite differences through newton's FK), for every DoF of the arms, neck and spine in
    a bent pose: axes, signs and subtree sums are right. With the feet as the support, a vertical virtual
    force F at a point x gives each leg joint τ = −a·((x − p) × F_i) (virtual work with the foot fixed), where
    F_i is the leg's half of F turned along the leg's line to x across the stance: no ankle inversion torque
    (a foot cannot hold one without rolling onto its edge), and the two legs' sideways parts cancel."""
    from crowdrise.humanoid import DOF_NAMES

    builder = cr.CrowdBuilder()
    pose = {"shoulder_flex_l": 1.1, "shoulder_abduct_r": 0.6, "elbow_l": 0.9, "elbow_r": 1.2, "neck_flex": 0.4}
    pose.update(lumbar_flex=0.3, thorax_bend=0.2, shoulder_rot_l=0.3)
    builder.add_character(pose=pose)
    model = builder.finalize(device="cpu")
    phys = model.physics
    q0 = phys.joint_q.numpy().copy()
    state = phys.state()
    mass = model.body_mass.numpy()[0]
    com_local = phys.body_com.numpy()

    def potential(q):
        newton.eval_fk(phys, wp.array(q, dtype=float), phys.joint_qd, state)
        X = state.body_q.numpy()
        c = np.array([X[b, :3] + quat_matrix(X[b, 3:]) @ com_local[b] for b in range(14)])
        return float((mass * 9.81 * c[:, 2]).sum())

    newton.eval_fk(phys, wp.array(q0, dtype=float), phys.joint_qd, state)
    out = wp.zeros(31, dtype=float)
    x = wp.vec3(0.05, 0.0, 0.9)  # midway between the feet across the stance, as the equal weights below have it
    F = wp.vec3(0.0, 0.0, 700.0)
    wp.launch(
        _support_kernel,
        dim=1,
        inputs=[
            state.body_q,
            phys.body_com,
            model.body_mass,
            phys.joint_X_p,
            phys.joint_axis,
            phys.joint_q,
            x,
            F,
            wp.vec4(0.0, 0.0, 0.5, 0.5),
        ],
        outputs=[out],
        device="cpu",
    )
    tau = out.numpy()
    eps = 1e-3
    carried = [k for k, n in enumerate(DOF_NAMES) if n.split("_")[0] in ("shoulder", "elbow", "neck")]
    carried += [k for k, n in enumerate(DOF_NAMES) if n.startswith(("lumbar", "thorax"))]
    for k in carried:
        qp, qm = q0.copy(), q0.copy()
        qp[7 + k] += eps
        qm[7 + k] -= eps
        grad = (potential(qp) - potential(qm)) / (2 * eps)
        assert tau[k] == pytest.approx(grad, abs=0.02 * max(1.0, abs(grad))), DOF_NAMES[k]
    # the support chains: virtual work of F at x when joint k turns with the foot fixed (pelvis side moves)
    newton.eval_fk(phys, wp.array(q0, dtype=float), phys.joint_qd, state)
    X = state.body_q.numpy().copy()  # (a CPU array's numpy() is a view: the next FK would overwrite it)
    x_np = np.array([x[0], x[1], x[2]])
    across = X[13, :3] - X[10, :3]
    across[2] = 0.0
    u = across / np.linalg.norm(across)
    leg_force = {
        foot: 0.5 * (np.array([F[0], F[1], F[2]]) + F[2] * u * np.dot(x_np - X[foot, :3], u) / (x_np[2] - X[foot, 2]))
        for foot in (10, 13)
    }
    assert np.allclose(leg_force[10] + leg_force[13], [F[0], F[1], F[2]], atol=1e-3 * F[2])  # x between the feet
    for name in ("ankle_invert_l", "ankle_invert_r"):
        assert abs(tau[DOF_NAMES.index(name)]) < 0.5, name
    for k, name in enumerate(DOF_NAMES):
        if not name.startswith(("hip", "knee", "ankle")):
            continue
        # turn joint k by ±eps with the pelvis fixed (FK), then hold the foot instead: the trunk side, and x
        # with it, moves by the inverse of the foot's motion; τ is the leg's force's virtual work per radian
        # (central differences: a one-sided step's O(eps) error, ~0.2 N m here, would hide a zero torque)
        foot = 10 if name.endswith("_l") else 13
        moved = []
        for step in (eps, -eps):
            qp = q0.copy()
            qp[7 + k] += step
            newton.eval_fk(phys, wp.array(qp, dtype=float), phys.joint_qd, state)
            Xp = state.body_q.numpy()
            Rf0, Rf1 = quat_matrix(X[foot, 3:]), quat_matrix(Xp[foot, 3:])
            moved.append(Rf0 @ Rf1.T @ (x_np - Xp[foot, :3]) + X[foot, :3])
        work = np.dot(leg_force[foot], moved[0] - moved[1]) / (2 * eps)
        assert tau[k] == pytest.approx(work, abs=0.02 * max(1.0, abs(work))), name


@wp.kernel
def _joint_error_kernel(
    target: wp.array[float], theta: wp.array[float], lower: float, upper: float, out: wp.array[float]
):
    i = wp.tid()
    out[i] = joint_error(target[i], theta[i], lower, upper)


def test_pd_error_survives_the_solvers_angle_wrap(one):
    """newton reconstructs a 3-DoF joint's angles wrapped to [-pi, pi): a shoulder flexed to 190 deg (past its
    160 deg limit) reads back as -170 deg. The PD error then takes the short way back (-0.59 rad toward a
    156 deg target), not 5.7 rad the long way round through the body; in-range readings keep their raw error,
    even beyond pi (the shoulder's flexion range is 210 deg wide)."""
    k = cr.humanoid.DOF_NAMES.index("shoulder_flex_l")
    q = one.physics.joint_q.numpy()
    q[7 + k] = np.radians(190.0)
    state = one.physics.state()
    newton.eval_fk(one.physics, wp.array(q, dtype=float), one.physics.joint_qd, state)
    q_back = wp.zeros_like(one.physics.joint_q)
    newton.eval_ik(one.physics, state, q_back, wp.zeros_like(one.physics.joint_qd))
    read = float(q_back.numpy()[7 + k])
    assert read == pytest.approx(np.radians(-170.0), abs=1e-3)

    lo = float(one.dof_lower.numpy()[0, k])
    hi = float(one.dof_upper.numpy()[0, k])
    target = np.radians(156.0)
    targets = wp.array([target, target, target], dtype=float)
    thetas = wp.array([read, np.radians(-45.0), np.radians(150.0)], dtype=float)
    out = wp.zeros(3, dtype=float)
    wp.launch(_joint_error_kernel, dim=3, inputs=[targets, thetas, lo, hi, out])
    e = out.numpy()
    assert e[0] == pytest.approx(np.radians(156.0 - 190.0), abs=1e-4)  # short way back from the wrapped reading
    assert e[1] == pytest.approx(np.radians(156.0 + 45.0), abs=1e-4)  # in range: the raw error, > pi
    assert e[2] == pytest.approx(np.radians(6.0), abs=1e-4)


def test_joint_ranges_round_trip_through_the_solvers_angle_reading(one):
    """Every pose inside the joint ranges must read back unchanged from newton's FK/IK: the solver limits and
    our PD servo both act on those readings. A 3-DoF joint is read as a decomposition whose middle angle lies in
    [-90, 90] deg and whose outer angles wrap at +-180 deg; a range reaching past either (the shoulder's
    abduction once went to 160 deg) reads back as a different angle triple, which the limits then fight at
    full stiffness. Random poses over the whole ranges, plus every range's corners, joint by joint."""
    lo = one.dof_lower.numpy()[0]
    hi = one.dof_upper.numpy()[0]
    rng = np.random.default_rng(3)
    poses = [lo + (hi - lo) * rng.uniform(0.0, 1.0, lo.shape) for _ in range(64)]
    poses += [np.where(rng.uniform(size=lo.shape) < 0.5, lo, hi) for _ in range(64)]
    q0 = one.physics.joint_q.numpy()
    qs = np.tile(q0, (len(poses), 1))
    for i, p in enumerate(poses):
        qs[i, 7 : 7 + len(p)] = p
    state = one.physics.state()
    worst = 0.0
    for i in range(len(poses)):
        newton.eval_fk(one.physics, wp.array(qs[i], dtype=float), one.physics.joint_qd, state)
        q_back = wp.zeros_like(one.physics.joint_q)
        newton.eval_ik(one.physics, state, q_back, wp.zeros_like(one.physics.joint_qd))
        err = np.abs(q_back.numpy()[7 : 7 + len(lo)] - qs[i, 7 : 7 + len(lo)])
        worst = max(worst, float(err.max()))
        k = int(np.argmax(err))
        assert err[k] < 1e-3, f"{cr.humanoid.DOF_NAMES[k]} pose {i} read back {err[k]:.3f} rad off"
    assert worst < 1e-3
