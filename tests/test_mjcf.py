"""The MJCF peer of the humanoid (crowdrise/mjcf.py) loads in MuJoCo and matches the crowdrise body (CPU)."""

from __future__ import annotations

import numpy as np
import pytest

import crowdrise as cr
from crowdrise.mjcf import humanoid_mjcf

mujoco = pytest.importorskip("mujoco")

BODIES = [cr.Morphology(), cr.Morphology(height=1.45, mass=48.0, girth_scale=1.3)]


@pytest.mark.parametrize("morph", BODIES)
def test_mjcf_matches_crowdrise_humanoid(morph):
    """Body and DoF counts, per-body masses and principal inertias, joint limits, dt and the PD torque limits of
    the MuJoCo model equal those of the finalized crowdrise model of the same morphology."""
    physics = cr.PhysicsConfig(shared_world=False)
    m = mujoco.MjModel.from_xml_string(humanoid_mjcf(morph, physics=physics))
    builder = cr.CrowdBuilder(physics)
    builder.add_character(morph)
    model = builder.finalize(device="cpu")

    assert m.nbody - 1 == cr.CrowdModel.body_count == 14  # minus MuJoCo's world body
    assert m.nv == cr.CrowdModel.qd_count and m.nq == cr.CrowdModel.coord_count and m.nu == cr.CrowdModel.dof_count
    assert m.opt.timestep == pytest.approx(physics.dt)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, m.nbody)]
    assert names == list(cr.BODY_NAMES)

    mass = model.physics.body_mass.numpy()
    np.testing.assert_allclose(m.body_mass[1:], mass, rtol=1e-6)
    assert m.body_mass.sum() == pytest.approx(model.layouts[0].total_mass, rel=1e-3)
    # MuJoCo stores principal moments (the shapes are axis-aligned, so newton's inertia is diagonal)
    inertia = model.physics.body_inertia.numpy().reshape(-1, 3, 3)
    np.testing.assert_allclose(
        np.sort(m.body_inertia[1:], axis=1), np.sort(np.linalg.eigvalsh(inertia), axis=1), rtol=1e-5
    )

    lay = model.layouts[0]
    hinge = m.jnt_range[1:]  # joint 0 is the free root
    np.testing.assert_allclose(hinge[:, 0], lay.dof_lower, atol=1e-7)
    np.testing.assert_allclose(hinge[:, 1], lay.dof_upper, atol=1e-7)
    np.testing.assert_allclose(m.actuator_forcerange[:, 1], lay.dof_torque_limit, rtol=1e-6)
    np.testing.assert_allclose(m.dof_damping[6:], model.dof_kd.numpy()[0], rtol=1e-5)


def test_mjcf_humanoid_stands_and_falls():
    """Held by its position servos, the nominal body released upright on the floor keeps its pelvis near the
    standing height for 0.5 s; tilted by 0.5 rad it falls onto the floor (pelvis below half height, contacts)."""
    m = mujoco.MjModel.from_xml_string(humanoid_mjcf())
    hip = cr.character_layout(cr.Morphology()).stand_pelvis_height
    d = mujoco.MjData(m)
    d.qpos[2] = hip + 0.002
    for _ in range(300):
        mujoco.mj_step(m, d)
    assert abs(d.qpos[2] - hip) < 0.05

    mujoco.mj_resetData(m, d)
    tilt = 0.5
    d.qpos[3:7] = (np.cos(tilt / 2), 0.0, np.sin(tilt / 2), 0.0)  # (w, x, y, z) about +Y: forward
    d.qpos[0] = hip * np.sin(tilt)
    d.qpos[2] = hip * np.cos(tilt) + 0.15
    for _ in range(1500):
        mujoco.mj_step(m, d)
    assert np.isfinite(d.qpos).all()
    assert d.qpos[2] < 0.5 * hip
    assert d.ncon > 0
