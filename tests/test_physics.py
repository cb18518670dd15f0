"""Physics of the foundation: standing under PD, dropped ragdolls, pushes, blasts, detection (CPU device).

One "lab" crowd runs once per session (module fixture) and several tests read its history, so Warp compiles
its kernels once. Characters are placed 6 m apart so they never touch each other.
"""

from __future__ import annotations

import math

import newton
import numpy as np
import pytest
import warp as wp

import crowdrise as cr
from crowdrise.kernels import apply_events, update_characters
from crowdrise.measure import lowest_point
from crowdrise.model import RisePhase

FPS = 60.0
SECONDS = 4.0

STAND = 0  # standing, unperturbed
DROP = 1  # dropped in a random pose, lowest point 0.5 m up
PUSH = 2  # standing, pushed at the chest at 0.5 s
RING = list(range(3, 9))  # a ring of six around a blast at 1.0 s


@pytest.fixture(scope="module")
def lab():
    builder = cr.CrowdBuilder(cr.PhysicsConfig(fps=FPS), seed=3, rise=False)  # falls and rest, no rise
    builder.add_character(position=(0.0, 0.0))
    builder.add_character(position=(6.0, 0.0), drop_height=0.5, seed=11)
    builder.add_character(position=(12.0, 0.0))
    builder.add_push(time=0.5, force=(450.0, 0.0, 0.0), duration=0.2, character=PUSH, body="chest")
    center = np.array([0.0, 14.0])
    for k in range(6):
        a = 2 * math.pi * k / 6
        builder.add_character(position=tuple(center + 1.2 * np.array([math.cos(a), math.sin(a)])), heading=a)
    builder.add_blast(center=(0.0, 14.0, 0.3), time=1.0, magnitude=60.0, radius=4.0, duration=0.15)
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    history = {"body_q": [], "phase": [], "time": []}
    for _ in range(int(SECONDS * FPS)):
        sim.step_frame()
        history["body_q"].append(sim.body_transforms().copy())
        history["phase"].append(sim.phases().copy())
        history["time"].append(sim.time)
    history = {k: np.asarray(v) for k, v in history.items()}
    return model, sim, history


def test_no_nan(lab):
    _, _, h = lab
    assert np.isfinite(h["body_q"]).all()


def test_standing_pose_held(lab):
    """A balanced standing pose held by PD on flat ground: pelvis height drifts < 2 cm over 2 s (and 4 s)."""
    model, _, h = lab
    z = h["body_q"][:, STAND, 0, 2]
    stand = model.layouts[STAND].stand_pelvis_height
    assert np.abs(z - stand).max() < 0.02, f"pelvis drift {np.abs(z - stand).max():.4f} m"
    xy = h["body_q"][:, STAND, 0, :2]
    assert np.linalg.norm(xy - xy[0], axis=1).max() < 0.05
    assert (h["phase"][:, STAND] == RisePhase.STANDING).all()


def test_dropped_ragdoll_rests_without_penetration(lab):
    """A dropped ragdoll: no NaN, ground penetration < 1 cm at every frame (impact included), comes to rest,
    rest detection fires.

    Dropped with its lowest point 0.5 m up, it lands at ~3 m/s, ~5 mm per 1/600 s step; XPBD (4 iterations)
    with a 5 mm collision skin keeps the geometry within 9 mm of the ground on the impact frame (measured
    8.9 mm) and rests it on the skin, just above the ground.
    """
    model, sim, h = lab
    lows = np.array([lowest_point(h["body_q"][f, DROP], model.layouts[DROP]) for f in range(len(h["time"]))])
    assert lows.min() > -0.01, f"penetration {lows.min():.4f} m"
    assert 0.0 < lows[-1] < 0.01, "at rest it lies on its collision skin"
    assert h["phase"][-1, DROP] == RisePhase.RESTING
    rested = sim.metrics()["time_rested"][DROP]
    assert 0.3 < rested < SECONDS
    # at rest means still: the last half second moves < 1 cm
    tail = h["body_q"][-30:, DROP, :, :3]
    assert np.abs(tail - tail[-1]).max() < 0.01


def test_push_knocks_over(lab):
    """A 450 N × 0.2 s push (90 N·s, ~1.3 m/s on 70 kg) at the chest topples a standing character."""
    _, sim, h = lab
    fallen = sim.metrics()["time_fallen"][PUSH]
    assert 0.5 <= fallen < 2.5
    # before the push it stood
    before = h["time"] < 0.5
    assert (h["phase"][before, PUSH] == RisePhase.STANDING).all()
    assert h["phase"][-1, PUSH] in (RisePhase.SETTLING, RisePhase.RESTING)
    assert h["body_q"][-1, PUSH, 0, 2] < 0.4


def test_blast_topples_ring(lab):
    _, sim, h = lab
    fallen = sim.metrics()["time_fallen"][RING]
    assert (fallen >= 1.0).all(), fallen
    # pushed radially outward from the blast centre
    start = h["body_q"][0, RING, 0, :2] - np.array([0.0, 14.0])
    end = h["body_q"][-1, RING, 0, :2] - np.array([0.0, 14.0])
    assert (np.linalg.norm(end, axis=1) > np.linalg.norm(start, axis=1) + 0.2).all()


def test_controller_writes_no_body_forces(lab):
    """Only the scene's perturbations appear in body_f: the controller writes joint torques only."""
    model, _, _ = lab
    # the spawn state: the blast ring stands inside the blast radius (after the run it has been thrown clear)
    s_in, s_out = model.state(), model.state()
    newton.eval_fk(model.physics, model.physics.joint_q, model.physics.joint_qd, s_in.physics)
    control = model.control()
    wp.copy(s_in.time, wp.array([1.05], dtype=float, device=model.device))  # inside the blast window
    s_in.physics.clear_forces()
    apply_events(model, s_in)
    events_only = s_in.physics.body_f.numpy().copy()
    assert np.abs(events_only).sum() > 0.0
    update_characters(model, s_in, s_out, control)
    np.testing.assert_array_equal(s_in.physics.body_f.numpy(), events_only)
    np.testing.assert_array_equal(s_out.physics.body_f.numpy(), 0.0)
    # and the torques it does write stay inside each character's strength
    torque = control.physics.joint_f.numpy().reshape(model.character_count, -1)
    assert np.abs(torque[:, :6]).max() == 0.0, "root DoFs must not be actuated"
    limit = model.dof_torque_limit.numpy()
    assert (np.abs(torque[:, 6:]) <= limit * (1 + 1e-5)).all()


def test_unstable_character_is_quarantined_without_taking_the_crowd_down():
    """A character whose state goes non-finite is detected on the device, frozen out and reported; its
    neighbour (touching distance, one shared world) keeps simulating with finite values."""
    builder = cr.CrowdBuilder(seed=9)
    builder.add_character(position=(0.0, 0.0))
    builder.add_character(position=(0.7, 0.0))
    builder.add_character(position=(1.4, 0.0), drop_height=0.3, seed=4)
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    for _ in range(10):
        sim.step_frame()
    qd = sim.state.physics.body_qd.numpy()
    qd[14 + 2] = np.nan  # inject the fault: character 1's chest velocity
    sim.state.physics.body_qd.assign(qd)
    for _ in range(30):
        sim.step_frame()
    phases = sim.phases()
    assert phases[1] == RisePhase.QUARANTINED
    assert phases[0] != RisePhase.QUARANTINED and phases[2] != RisePhase.QUARANTINED
    bq = sim.body_transforms()
    assert np.isfinite(bq).all()
    assert (bq[1, :, 0] < -900.0).all() and (bq[1, :, 2] > 5.0).all()  # parked out of the scene
    assert np.abs(bq[0, 0, 2] - model.layouts[0].stand_pelvis_height) < 0.05  # still standing
    m = sim.metrics()
    assert 0.15 < m["time_quarantined"][1] < 0.25 and m["time_quarantined"][0] == -1.0


def test_quarantine_does_not_fling_a_character_lying_on_the_broken_one():
    """Contagion: a character lying on top of one that breaks must not be flung. The frame's contacts are found
    once, before its substeps; a broken character is held in place (kinematic, zero velocity) for the rest of
    the frame and parked only before the next collision pass. Parking it mid-frame would leave a contact whose
    body jumped 1 km: a huge penetration the solver resolves by throwing the neighbour (hundreds of m/s)."""
    builder = cr.CrowdBuilder(seed=2)
    builder.add_character(position=(0.0, 0.0), heading=0.0, drop_height=0.05, lying="prone", seed=1)
    builder.add_character(position=(0.0, 0.0), heading=1.2, drop_height=0.45, lying="prone", seed=2)
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    for _ in range(30):
        sim.step_frame()
    bq = sim.body_transforms()
    assert bq[1, 0, 2] > bq[0, 0, 2] + 0.1  # the second lies on the first
    qd = sim.state.physics.body_qd.numpy()
    qd[2] = np.nan  # inject the fault: the lower character's chest velocity
    sim.state.physics.body_qd.assign(qd)
    top_speed = 0.0
    for _ in range(20):
        sim.step_frame()
        v = sim.state.physics.body_qd.numpy().reshape(2, -1, 6)[1]
        top_speed = max(top_speed, float(np.abs(v).max()))
    phases = sim.phases()
    assert phases[0] == RisePhase.QUARANTINED
    assert phases[1] != RisePhase.QUARANTINED
    assert top_speed < 20.0  # it drops onto the ground once the broken body is parked, no more
    assert np.isfinite(sim.body_transforms()[1]).all()
