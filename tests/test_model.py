"""Morphology, crowd building, batch invariance and determinism (CPU device)."""

from __future__ import annotations

import time

import newton
import numpy as np
import pytest
import warp as wp

import crowdrise as cr
from crowdrise.character import ContactMaterial, add_character_articulation
from crowdrise.humanoid import BODY_NAMES

BODIES = [
    cr.Morphology(),
    cr.Morphology(height=1.45, mass=48.0),  # short
    cr.Morphology(height=2.05, mass=95.0),  # tall
    cr.Morphology(height=1.75, mass=120.0, girth_scale=1.5),  # heavy
    cr.Morphology(height=1.8, mass=75.0, arm_scale=1.3, leg_scale=1.15),  # long limbs
]


@pytest.mark.parametrize("morph", BODIES)
def test_height_and_mass_reproduced(morph):
    """Requested height and mass come out within 1 % (measured from the shapes and the finalized model)."""
    lay = cr.character_layout(morph)
    assert abs(lay.standing_height() - morph.height) / morph.height < 0.01
    assert abs(lay.total_mass - morph.mass) / morph.mass < 0.01
    assert lay.dof_count >= 30


def test_model_mass_and_inertia_match_shapes():
    """The crowd's per-character mass properties (patched onto replicated nominal characters) equal those
    newton computes when it builds each morphology directly from its shapes."""
    builder = cr.CrowdBuilder()
    for i, m in enumerate(BODIES):
        builder.add_character(m, position=(3.0 * i, 0.0))
    model = builder.finalize(device="cpu")
    mass = model.physics.body_mass.numpy().reshape(len(BODIES), -1)
    inertia = model.physics.body_inertia.numpy().reshape(len(BODIES), len(BODY_NAMES), 3, 3)
    for i, m in enumerate(BODIES):
        assert abs(mass[i].sum() - m.mass) / m.mass < 0.01
        ref = newton.ModelBuilder(up_axis=newton.Axis.Z)
        lay = cr.character_layout(m)
        z = np.zeros(lay.dof_count)
        add_character_articulation(ref, lay, material=ContactMaterial(), drive_ke=z, drive_kd=z)
        np.testing.assert_allclose(mass[i], np.array(ref.body_mass), rtol=1e-5)
        np.testing.assert_allclose(
            inertia[i], np.array([np.array(I).reshape(3, 3) for I in ref.body_inertia]), rtol=1e-4, atol=1e-7
        )
        # a box's inertia about its long axis is the smallest: sanity of the shape-consistent tensor
        I_pelvis = inertia[i, 0]
        assert np.all(np.linalg.eigvalsh(I_pelvis) > 0)


def test_strength_and_gains_scale_with_body():
    """Torque limits scale with mass (and height above nominal); PD stiffness with driven inertia."""
    from crowdrise.humanoid import TORQUE_REFERENCE_HEIGHT, TORQUE_REFERENCE_MASS

    ref = cr.Morphology(mass=TORQUE_REFERENCE_MASS, height=TORQUE_REFERENCE_HEIGHT)  # the torque table's body
    nominal = cr.character_layout(ref)
    short, tall = BODIES[1], BODIES[2]
    small, big = cr.character_layout(short), cr.character_layout(tall)
    assert short.height < ref.height < tall.height
    # short: mass-scaled only
    np.testing.assert_allclose(small.dof_torque_limit / nominal.dof_torque_limit, short.mass / ref.mass, rtol=1e-6)
    # tall: the limit over the weight's moment (mass x height) is the nominal body's
    per_moment = big.dof_torque_limit / (tall.mass * tall.height)
    np.testing.assert_allclose(per_moment, nominal.dof_torque_limit / (ref.mass * ref.height), rtol=1e-6)
    from crowdrise.builder import drive_gains

    kp_s, _ = drive_gains(small, cr.DriveConfig(), cr.PhysicsConfig().dt)
    kp_b, _ = drive_gains(big, cr.DriveConfig(), cr.PhysicsConfig().dt)
    assert (kp_b >= kp_s).all()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"height": 0.1}, "height"), ({"mass": -3.0}, "mass"), ({"arm_scale": 9.0}, "arm_scale")],
)
def test_impossible_bodies_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cr.Morphology(**kwargs)


def test_build_1024_characters_fast():
    """Building and finalizing 1,024 characters of random morphology takes well under 10 s on CPU."""
    wp.init()
    t0 = time.perf_counter()
    builder = cr.CrowdBuilder(seed=1)
    builder.add_character_grid(
        1024,
        spacing=1.5,
        morphologies=lambda rng, i: cr.Morphology(
            height=float(rng.uniform(1.4, 2.0)), mass=float(rng.uniform(45, 110))
        ),
    )
    model = builder.finalize(device="cpu")
    elapsed = time.perf_counter() - t0
    assert model.character_count == 1024
    assert model.physics.body_count == 1024 * len(BODY_NAMES)
    assert elapsed < 10.0, f"build + finalize took {elapsed:.1f} s"


def test_layouts_and_errors():
    builder = cr.CrowdBuilder(seed=2)
    ids = builder.add_character_disc(12, radius=4.0, min_distance=1.2)
    assert len(ids) == 12
    pos = np.array([c.position for c in builder.characters])
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(12) * 10
    assert d.min() >= 1.2 - 1e-9 and np.linalg.norm(pos, axis=1).max() <= 4.0
    with pytest.raises(ValueError, match="do not fit"):
        builder.add_character_disc(500, radius=2.0, min_distance=1.0)
    with pytest.raises(ValueError, match="positive integer"):
        builder.add_character_grid(0)
    with pytest.raises(ValueError, match="push body"):
        builder.add_push(time=0.0, force=(1, 0, 0), body="tail")
    with pytest.raises(ValueError, match="solver"):
        cr.CrowdBuilder(cr.PhysicsConfig(solver="bullet"))


def _drop_run(count: int, frames: int, *, shared: bool, seed: int = 5) -> np.ndarray:
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=shared), seed=seed)
    for i in range(count):
        # separate worlds: all at the origin (identical inputs); shared world: 3 m apart
        pos = (3.0 * i, 0.0) if shared else (0.0, 0.0)
        builder.add_character(cr.Morphology(height=1.6, mass=60.0), position=pos, drop_height=0.4, seed=seed)
    builder.add_push(time=0.05, force=(0.0, 300.0, 0.0), duration=0.1, body="pelvis")
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    for _ in range(frames):
        sim.step_frame()
    return sim.body_transforms()


def test_batch_invariance_separate_worlds():
    """N copies of one character in separate worlds behave exactly like one character alone (bitwise)."""
    one = _drop_run(1, 45, shared=False)
    many = _drop_run(4, 45, shared=False)
    for c in range(4):
        np.testing.assert_array_equal(many[c], one[0])


def test_determinism_same_seed():
    """Same scene and seed: bit-identical states; another seed gives another fall."""
    a = _drop_run(2, 30, shared=True, seed=7)
    b = _drop_run(2, 30, shared=True, seed=7)
    assert np.isfinite(a).all()
    np.testing.assert_array_equal(a, b)
    c = _drop_run(2, 30, shared=True, seed=8)
    assert np.abs(a - c).max() > 1e-3


def test_posed_spawn_rests_flat_on_the_ground():
    """A character spawned in a crouch (``pose``) has its trunk pitched so the soles are flat and is lowered
    onto its collision skin: its lowest point sits 5 mm up and the CoM starts over the feet polygon."""
    from crowdrise.measure import lowest_point

    pose = {"hip_flex_l": 2.15, "hip_flex_r": 2.15, "knee_l": 2.0, "knee_r": 2.0}
    pose |= {"ankle_flex_l": 0.43, "ankle_flex_r": 0.43, "shoulder_flex_l": 1.5, "shoulder_flex_r": 1.5}
    builder = cr.CrowdBuilder()
    builder.add_character(pose=pose)
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    bq = sim.body_transforms()[0]
    assert abs(lowest_point(bq, model.layouts[0]) - 0.005) < 1e-4
    for foot in (10, 13):
        up = bq[foot, 3:]  # sole flat: the foot's z axis is vertical
        from crowdrise.measure import quat_matrix

        assert quat_matrix(up)[2, 2] > 0.999
    sim.step_frame()
    assert sim.state.support_distance.numpy()[0] < 0.0
    with pytest.raises(ValueError, match="unknown DoF"):
        builder.add_character(pose={"tail": 1.0})


def test_shape_bounding_radius_matches_newton():
    """builder.shape_bounding_radius (used for shapes rescaled after replication) gives the radius newton's own
    add_shape_* stores for the same primitive."""
    from crowdrise.builder import shape_bounding_radius

    b = newton.ModelBuilder(up_axis=newton.Axis.Z)
    body = b.add_link()
    cases = [
        (newton.GeoType.BOX, (0.11, 0.07, 0.23), lambda: b.add_shape_box(body, hx=0.11, hy=0.07, hz=0.23)),
        (newton.GeoType.CAPSULE, (0.05, 0.19), lambda: b.add_shape_capsule(body, radius=0.05, half_height=0.19)),
        (newton.GeoType.SPHERE, (0.09,), lambda: b.add_shape_sphere(body, radius=0.09)),
    ]
    for kind, size, add in cases:
        s = add()
        assert shape_bounding_radius(kind, size) == pytest.approx(b.shape_collision_radius[s], rel=1e-6)
    with pytest.raises(ValueError):
        shape_bounding_radius(newton.GeoType.MESH, (1.0, 1.0, 1.0))
