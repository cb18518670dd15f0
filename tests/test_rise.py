"""The rise controller's phase 2 on the CPU device: crouched characters of three sizes stand up by joint torques
alone and stay standing; characters pushed in phase 2, phase 1 and phase 0 fall, settle and try again; supine and
side-lying characters roll onto their front (phase 0's roll); the controller writes no body force.

The full rise from lying (phases 0 and 1) is experimental and measured by ``benchmarks/rise_success.py``, not
asserted here.
"""

from __future__ import annotations

import newton
import numpy as np
import pytest
import warp as wp

import crowdrise as cr
from crowdrise.kernels import apply_events, update_characters

DEFAULTS = cr.RiseParams()
ROLL_LAND_MIN = DEFAULTS["roll_land_min"]
ROLL_LAND_MAX = DEFAULTS["roll_land_max"]
TUCK_CLEAR_NOMINAL = DEFAULTS["tuck_clear_nominal"]

SIZES = (0.85, 1.0, 1.15)
CROUCH = {
    "hip_flex_l": 1.9,
    "hip_flex_r": 1.9,
    "knee_l": 1.6,
    "knee_r": 1.6,
    "ankle_flex_l": 0.43,
    "ankle_flex_r": 0.43,
    "shoulder_flex_l": 1.5,
    "shoulder_flex_r": 1.5,
}
FOLD = {
    "hip_flex_l": 1.6,
    "hip_flex_r": 1.6,
    "knee_l": 1.0,
    "knee_r": 1.0,
    "ankle_flex_l": 0.43,
    "ankle_flex_r": 0.43,
    "lumbar_flex": 0.35,
    "thorax_flex": 0.3,
    "shoulder_flex_l": 1.3,
    "shoulder_flex_r": 1.3,
}
# deep squats with the CoM behind the soles and the ankles at their 25 deg stop (a hop's crouch is like them):
# the pelvis can come forward only by rising, and a rounded back drifts sideways unless the CoM servo integrates
DEEP = {
    "hip_flex_l": 1.8,
    "hip_flex_r": 1.8,
    "knee_l": 2.2,
    "knee_r": 2.2,
    "hip_abduct_l": 0.2,
    "hip_abduct_r": 0.2,
    "ankle_flex_l": 0.436,
    "ankle_flex_r": 0.436,
    "lumbar_flex": 0.35,
    "thorax_flex": 0.3,
    "shoulder_flex_l": 1.2,
    "shoulder_flex_r": 1.2,
}
# folded further forward, its CoM ahead of its toes: in phase 1 when pushed (the FOLD body's CoM is just inside its
# toes and, with both palms in the air, it goes straight on to phase 2)
REACH = FOLD | {"knee_l": 0.8, "knee_r": 0.8}
DEEP_ROUND = DEEP | {"knee_l": 1.9, "knee_r": 1.9, "lumbar_flex": 0.6, "thorax_flex": 0.52}
SECONDS = 8.0
PUSHED = len(SIZES)
FOLDED = PUSHED + 1
CRAWL_PUSHED = FOLDED + 1  # folded forward (phase 1), shoved off its hands and feet at CRAWL_PUSH_TIME
ROLL_PUSHED = FOLDED + 2  # lying prone, shoved while it works its way up (phase 0) at ROLL_PUSH_TIME
ON_BACK = FOLDED + 3  # lying supine, then on its side: phase 0 rolls them onto their front
ON_SIDE = FOLDED + 4
STRONG = FOLDED + 5  # lying supine at 3x nominal strength: lands on its front from the roll at full torque
DEEP_SQUATS = (FOLDED + 6, FOLDED + 7)
CRAWL_PUSH_TIME = 0.1
ROLL_PUSH_TIME = 2.0


def _group(phases: np.ndarray) -> np.ndarray:
    """Each phase's coarse group (phase 0's sub-phases are ROLLING, RISEN is STANDING)."""
    return np.vectorize(cr.phase_group, otypes=[np.int32])(phases)


def _morph(scale: float) -> cr.Morphology:
    nominal = cr.Morphology()
    return cr.Morphology(height=nominal.height * scale, mass=nominal.mass * scale**2.5)


@pytest.fixture(scope="module")
def rise():
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=False), seed=5, rise=True)
    for i, s in enumerate(SIZES):
        builder.add_character(_morph(s), position=(3.0 * i, 0.0), pose=CROUCH, start_phase="lifting")
    builder.add_character(position=(3.0 * PUSHED, 0.0), pose=CROUCH, start_phase="lifting")
    # mid-rise (phase 2 takes ~2 s from this crouch): a shove from behind
    builder.add_push(time=0.8, force=(700.0, 0.0, 0.0), duration=0.25, character=PUSHED, body="chest")
    # folded forward, hands reaching down: phase 1 hands over to phase 2 once the CoM is over the feet
    builder.add_character(_morph(1.15), position=(3.0 * FOLDED, 0.0), pose=FOLD, start_phase="crawling")
    # a push in every rise phase: each one is knocked over, settles and starts a new attempt
    builder.add_character(position=(3.0 * CRAWL_PUSHED, 0.0), pose=REACH, start_phase="crawling")
    builder.add_push(time=CRAWL_PUSH_TIME, force=(0.0, 1500.0, 0.0), duration=0.2, character=CRAWL_PUSHED)
    builder.add_character(position=(3.0 * ROLL_PUSHED, 0.0), drop_height=0.05, lying="prone", seed=10)
    builder.add_push(time=ROLL_PUSH_TIME, force=(0.0, 2000.0, 0.0), duration=0.25, character=ROLL_PUSHED)
    builder.add_character(_morph(0.85), position=(3.0 * ON_BACK, 0.0), drop_height=0.05, lying="supine", seed=11)
    builder.add_character(_morph(1.15), position=(3.0 * ON_SIDE, 0.0), drop_height=0.05, lying="side", seed=12)
    strong = cr.Morphology(strength=3.0)
    builder.add_character(strong, position=(3.0 * STRONG, 0.0), drop_height=0.05, lying="supine", seed=10)
    for c, pose in zip(DEEP_SQUATS, (DEEP, DEEP_ROUND), strict=True):
        builder.add_character(position=(3.0 * c, 0.0), pose=pose, start_phase="lifting")
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    phases, pelvis = [], []
    for _ in range(int(SECONDS * model.physics_config.fps)):
        sim.step_frame()
        phases.append(sim.phases().copy())
        pelvis.append(sim.body_transforms()[:, 0, 2].copy())
    sim.subphases = np.array(phases)  # the explicit phases, sub-phases included
    return model, sim, _group(np.array(phases)), np.array(pelvis)


def test_crouched_characters_of_three_sizes_stand_up_and_stay_standing(rise):
    model, sim, phases, pelvis = rise
    fps = int(model.physics_config.fps)
    stand = model.character_stand_pelvis_height.numpy()
    last = slice(len(phases) - 2 * fps, None)  # the final 2 s
    for c in range(len(SIZES)):
        assert (phases[last, c] == cr.RisePhase.STANDING).all(), f"size {SIZES[c]}: {cr.RisePhase(phases[-1, c])}"
        assert (pelvis[last, c] >= 0.9 * stand[c]).all(), f"size {SIZES[c]} pelvis {pelvis[-1, c]:.3f}"
    m = sim.metrics()
    assert (m["attempts"][: len(SIZES)] == 0).all()
    assert (m["time_quarantined"] < 0).all()
    assert (m["peak_torque_ratio"] <= 1.0 + 1e-5).all(), "torques stay inside each character's strength"


def test_support_slip_is_the_contact_points_drift_from_where_they_were_planted(rise):
    """support_slip sums, over each interval a limb is a support, the farthest its contact point (palm, sole
    centre) drifts on the ground from where it was planted. Phase 2 from a crouch keeps its feet where they are:
    a few cm at most. The metric includes every interval still open (rise.slip, the farthest drift so far; -1
    where a limb is not a support), and once standing no limb is a support. (The old metric was a path length of
    the forearm's and the foot's centres and counted the feet through the push-up and the tuck and the hands
    through the roll: ~4 m in every rise from the ground.)"""
    _model, sim, phases, _ = rise
    slip = sim.metrics()["support_slip"]
    open_drift = sim.state.rise.slip.numpy()
    assert (slip >= 0.0).all()
    assert (slip[: len(SIZES)] < 0.05).all(), slip[: len(SIZES)]
    assert (slip >= np.maximum(open_drift, 0.0).sum(axis=1) - 1e-5).all()
    standing = phases[-1] == cr.RisePhase.STANDING
    assert standing.sum() >= len(SIZES)
    assert (open_drift[standing] == -1.0).all()


@pytest.mark.parametrize("character", DEEP_SQUATS, ids=["deep", "deep-rounded"])
def test_deep_squat_with_the_com_behind_the_soles_stands_up(rise, character):
    model, sim, phases, pelvis = rise
    fps = int(model.physics_config.fps)
    last = slice(len(phases) - 2 * fps, None)
    assert (phases[last, character] == cr.RisePhase.STANDING).all(), cr.RisePhase(phases[-1, character]).name
    assert (pelvis[last, character] >= 0.9 * model.character_stand_pelvis_height.numpy()[character]).all()
    assert sim.metrics()["attempts"][character] == 0


def test_pushed_mid_rise_falls_settles_and_tries_again(rise):
    _, sim, phases, _ = rise
    seq = phases[:, PUSHED]
    seen = [int(p) for i, p in enumerate(seq) if i == 0 or p != seq[i - 1]]
    assert seen[0] == cr.RisePhase.LIFTING
    i_fall = seen.index(cr.RisePhase.FALLING)
    assert cr.RisePhase.SETTLING in seen[i_fall:]
    assert cr.RisePhase.ROLLING in seen[i_fall:], f"no new attempt: {[cr.RisePhase(p).name for p in seen]}"
    assert sim.metrics()["attempts"][PUSHED] >= 1


@pytest.mark.parametrize(
    ("character", "push_time", "phase"),
    [(CRAWL_PUSHED, CRAWL_PUSH_TIME, cr.RisePhase.CRAWLING), (ROLL_PUSHED, ROLL_PUSH_TIME, cr.RisePhase.ROLLING)],
    ids=["phase1", "phase0"],
)
def test_pushed_in_phase_0_and_1_falls_settles_and_tries_again(rise, character, push_time, phase):
    """Phase 2 is covered above; a shove in phase 1 or phase 0 (CoM faster than the rise ever moves it) ends the
    attempt as a fall, the body settles, and a new attempt starts (the attempt counter grows)."""
    model, sim, phases, _ = rise
    fps = model.physics_config.fps
    seq = phases[:, character]
    k = int(round(push_time * fps)) - 1  # the frame just before the push
    assert seq[k] == phase, f"in {cr.RisePhase(seq[k]).name} when pushed, not {phase.name}"
    after = [int(p) for i, p in enumerate(seq[k:]) if i == 0 or p != seq[k + i - 1]]
    assert cr.RisePhase.FALLING in after, [cr.RisePhase(p).name for p in after]
    i_fall = after.index(cr.RisePhase.FALLING)
    assert cr.RisePhase.SETTLING in after[i_fall:]
    assert cr.RisePhase.ROLLING in after[after.index(cr.RisePhase.SETTLING, i_fall) :], "no new attempt"
    attempts_before = 1 if phase == cr.RisePhase.ROLLING else 0  # the prone one was already on its first
    assert sim.metrics()["attempts"][character] >= attempts_before + 1


def test_folded_character_rises_through_phase_1_and_2(rise):
    model, sim, phases, pelvis = rise
    seq = phases[:, FOLDED]
    assert seq[0] in (cr.RisePhase.CRAWLING, cr.RisePhase.LIFTING)
    assert cr.RisePhase.LIFTING in seq
    last = slice(len(phases) - 2 * int(model.physics_config.fps), None)
    assert (seq[last] == cr.RisePhase.STANDING).all()
    assert (pelvis[last, FOLDED] >= 0.9 * model.character_stand_pelvis_height.numpy()[FOLDED]).all()
    assert sim.metrics()["attempts"][FOLDED] == 0


def test_rise_controller_writes_no_body_forces(rise):
    """While characters rise, update_characters leaves body_f untouched (joint torques only)."""
    model, _, _, _ = rise
    s_in, s_out = model.state(), model.state()
    newton.eval_fk(model.physics, model.physics.joint_q, model.physics.joint_qd, s_in.physics)
    control = model.control()
    wp.copy(s_in.time, wp.array([0.9], dtype=float, device=model.device))  # inside the push
    s_in.physics.clear_forces()
    apply_events(model, s_in)
    events_only = s_in.physics.body_f.numpy().copy()
    assert np.abs(events_only).sum() > 0.0
    update_characters(model, s_in, s_out, control)
    assert (s_out.phase.numpy()[:FOLDED] == cr.RisePhase.LIFTING).all()
    np.testing.assert_array_equal(s_in.physics.body_f.numpy(), events_only)
    np.testing.assert_array_equal(s_out.physics.body_f.numpy(), 0.0)
    torque = control.physics.joint_f.numpy().reshape(model.character_count, -1)
    assert np.abs(torque[:, :6]).max() == 0.0, "root DoFs must not be actuated"
    assert np.abs(torque[:, 6:]).max() > 1.0, "the rise does actuate the joints"


@pytest.mark.parametrize("character", [ON_BACK, ON_SIDE], ids=["supine", "side"])
def test_lying_on_the_back_or_side_rolls_onto_the_front(rise, character):
    """Phase 0's roll: a body lying on its back (or on its side, which settles onto its back) plants its leading
    foot, bridges off it and reaches across, and gets onto its front: the pelvis's belly axis points down (below
    -0.6 vertical), which starts the roll's landing (or, from rest, the push-up). Before this roll, supine bodies
    never turned over."""
    model, sim, _phases, _pelvis = rise
    sub = sim.subphases[:, character]
    assert (sub == cr.RisePhase.ROLLING).any()
    on_front = np.isin(sub, (cr.RisePhase.ROLL_LANDING, cr.RisePhase.PUSH_UP, cr.RisePhase.TUCK))
    assert on_front.any(), "never got onto its front"
    first = int(np.argmax(on_front)) / model.physics_config.fps
    assert first < 6.0  # the roll takes ~2-3 s after the body has come to rest


def test_the_roll_lands_braced_and_the_push_up_starts_face_down(rise):
    """The roll drops the body from its side onto its front at ~5 rad/s. Unbraced (the push-up's arms swinging to
    their goals) most supine bodies rolled on over the leading side onto their back; braced (the leading palm
    beside the chest, the lower arm overhead, the legs apart) the supine body stops face down and, once it turns
    slower than 1 rad/s (or after 2 s), starts the push-up still in the roll's attempt: it never rolled off."""
    model, sim, phases, _pelvis = rise
    c = ON_BACK
    landed = sim.subphases[:, c] == cr.RisePhase.ROLL_LANDING
    assert landed.any(), "the roll never landed on the front"
    start = int(np.argmax(landed))
    pushing = sim.subphases[start:, c] == cr.RisePhase.PUSH_UP
    assert pushing.any(), "no push-up after the landing"
    end = start + int(np.argmax(pushing))
    assert (phases[start:end, c] == cr.RisePhase.ROLLING).all(), "rolled off its front while landing"
    fps = model.physics_config.fps
    assert ROLL_LAND_MIN <= (end - start) / fps <= ROLL_LAND_MAX + 2.0 / fps


def test_a_strong_character_lands_from_the_roll_without_going_unstable(rise):
    """At the end of the roll the body drops onto its front and the push-up's weight support starts while it is
    still moving. The support's CoM damping (a virtual force realised as joint torques) grew with the landing
    speed without bound: at 3x strength the clamp let it through and spun a foot to ~1,700 rad/s (quarantined
    at 2.5 s, as were 12 of 18 strong supine and side-lying probes within 8 s). It is capped now."""
    _model, sim, phases, _pelvis = rise
    assert (sim.subphases[:, STRONG] == cr.RisePhase.PUSH_UP).any(), "never reached the push-up (the landing)"
    assert not (phases[:, STRONG] == cr.RisePhase.QUARANTINED).any()
    assert sim.metrics()["time_quarantined"][STRONG] < 0


def test_child_sized_bodies_land_from_the_roll_without_going_unstable():
    """A 1 m, 16 kg body has feet light enough that the push-up's weight support alone spun one as the roll
    landed: with the hands still swinging into place the support went through both feet's chains (Jᵀ F), and the
    leg still crossed over from the roll was in the air (~500 rad/s in one substep). 11 of 20 supine and
    side-lying children were quarantined within 6 s, these 6 seeds by 2.8 s. Only legs on the ground bear now,
    through the knees on hands and knees. (The push-up now starts only once the roll's landing is calm: "landed"
    here is the body reaching its front, the landing's start.)"""
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=False), seed=5, rise=True)
    child = cr.Morphology(height=1.0, mass=16.0)
    seeds = (10, 12, 13, 14, 15, 18)
    for k, seed in enumerate(seeds):
        builder.add_character(child, position=(3.0 * k, 0.0), drop_height=0.05, lying="supine", seed=seed)
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    reached = np.zeros(len(seeds), dtype=bool)
    for _ in range(int(3.5 * model.physics_config.fps)):
        sim.step_frame()
        reached |= np.isin(sim.phases(), (cr.RisePhase.ROLL_LANDING, cr.RisePhase.PUSH_UP, cr.RisePhase.TUCK))
        assert not (sim.phases() == cr.RisePhase.QUARANTINED).any(), f"t = {sim.time:.2f} s"
    assert reached.sum() >= len(seeds) // 2, "the landing this test is about mostly happened"


def test_in_a_shared_world_the_roll_turns_away_from_standing_neighbours_or_waits():
    """In a crowd the roll's sweep (the pelvis travels ~0.5 m to one side, the leading arm and leg swing across)
    knocked standing neighbours over. This supine body rolls toward +y on its own; with someone standing 0.9 m
    away on that side it leads with its other side and rolls away from them, and with people standing on both
    sides it rests and keeps waiting (past the 4 s after which a timed fallback rolled) instead of rolling into
    either."""
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=True), seed=5, rise=True)
    builder.add_character(position=(0.0, 0.0), drop_height=0.05, lying="supine", seed=11)
    builder.add_character(position=(0.0, 0.9))
    builder.add_character(position=(10.0, 0.0), drop_height=0.05, lying="supine", seed=11)
    builder.add_character(position=(10.0, 0.9))
    builder.add_character(position=(10.0, -0.9))
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    y0 = sim.body_transforms()[0, 0, 1]
    landed_y = None
    for _ in range(int(5.0 * model.physics_config.fps)):
        sim.step_frame()
        if landed_y is None and sim.phases()[0] in (cr.RisePhase.PUSH_UP, cr.RisePhase.TUCK):
            landed_y = sim.body_transforms()[0, 0, 1]
    phases = sim.phases()
    assert landed_y is not None, "never rolled onto its front"
    assert landed_y < y0 - 0.2, "rolled toward the standing neighbour"
    assert (phases[[1, 3, 4]] == cr.RisePhase.STANDING).all()
    assert phases[2] == cr.RisePhase.RESTING, "blocked on both sides: still waiting"


def test_the_push_up_ends_on_hands_and_knees_with_the_chest_up():
    """Phase 0's push-up from prone ends on hands and knees: the arms straightened under the shoulders, so the
    shoulders stand at least 0.6 of the arm's length (0.74 m shoulder to palm here) off the ground and the head
    is clear of it, when the tuck starts. (Before the hands could reach their goal beside the shoulders, the
    chest stayed on the floor: shoulders ~0.2 m, the head on the ground.)"""
    from crowdrise.humanoid import BODY_NAMES

    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=False), seed=1, rise=True)
    for k in range(3):
        builder.add_character(position=(3.0 * k, 0.0), heading=0.7 * k, drop_height=0.05, lying="prone", seed=10 + k)
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    arm = model.character_limb_length.numpy()[:, 2:4].sum(axis=1)  # upper arm + forearm to the palm [m]
    shoulders = [BODY_NAMES.index("upper_arm_l"), BODY_NAMES.index("upper_arm_r")]
    head = BODY_NAMES.index("head")
    at_tuck = {}
    for _ in range(int(6.0 * model.physics_config.fps)):
        sim.step_frame()
        q = sim.body_transforms()
        for c in np.nonzero(sim.phases() == cr.RisePhase.TUCK)[0]:
            at_tuck.setdefault(int(c), (q[c, shoulders, 2].mean(), q[c, head, 2]))
        if len(at_tuck) == 3:
            break
    assert sorted(at_tuck) == [0, 1, 2], "every prone body reaches the tuck"
    for c, (shoulder_z, head_z) in at_tuck.items():
        assert shoulder_z >= 0.6 * arm[c], f"character {c}: shoulders {shoulder_z:.2f} m up at the tuck"
        assert head_z >= 0.3, f"character {c}: head {head_z:.2f} m up at the tuck"


def test_a_thick_bodied_prone_character_tucks_its_feet_under_and_reaches_phase_2():
    """A thick thigh and trunk (girth 1.2) meet sooner as the knee folds up under the body: driven on to the
    nominal body's hip fold, the thigh pried the trunk up and back off the hands and the body fell over backwards
    from the tuck (rise_success prone, girth 1.2: 6/16 stood). The tuck's hip fold is cut by the body's own
    thigh-to-belly clearance, so these (nominal to 1.1x height) reach phase 2 from the tuck without falling.
    (Short thick bodies still fail more: one of 0.9x height tucked and collapsed in this set-up.)"""
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=False), seed=1, rise=True)
    for k in range(3):
        morph = cr.Morphology(height=1.75 * (1.0 + 0.05 * k), mass=70.0 + 10.0 * k, girth_scale=1.2)
        builder.add_character(
            morph, position=(3.0 * k, 0.0), heading=0.7 * k, drop_height=0.05, lying="prone", seed=10 + k
        )
    model = builder.finalize(device="cpu")
    sim = cr.CrowdSimulator(model)
    tucked, lifted = set(), set()
    for _ in range(int(8.0 * model.physics_config.fps)):
        sim.step_frame()
        phase = sim.phases()
        for c in range(3):
            if phase[c] == cr.RisePhase.TUCK:
                tucked.add(c)
            if c in tucked and phase[c] == cr.RisePhase.LIFTING:
                lifted.add(c)
            assert not (c in tucked and c not in lifted and phase[c] == cr.RisePhase.FALLING), f"{c} fell from the tuck"
        if len(lifted) == 3:
            break
    assert lifted == {0, 1, 2}, f"tucked {sorted(tucked)}, reached phase 2 {sorted(lifted)}"


@pytest.mark.parametrize("height", [1.4, 1.75, 2.1])
def test_the_tucks_nominal_clearance_matches_the_nominal_body(height):
    """tuck_clear_nominal copies the humanoid's proportions ((thigh radius + abdomen half-depth) / thigh length of a
    girth-1.0 body): it must sit just above that body's own ratio, at any height, so girth 1.0 gets no hip cut and
    the cut starts right above it. Fails if the humanoid's proportions change without the constant."""
    from crowdrise.humanoid import BODY_NAMES, character_layout

    layout = character_layout(cr.Morphology(height=height))
    thigh = layout.shapes[BODY_NAMES.index("thigh_l")].size[0]
    abdomen = layout.shapes[BODY_NAMES.index("abdomen")].size[0]
    clear = (thigh + abdomen) / layout.limb_lengths["thigh"]
    assert clear <= TUCK_CLEAR_NOMINAL < clear + 1.0e-3
