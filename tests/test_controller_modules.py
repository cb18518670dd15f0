"""The controller's modules one at a time on the CPU device: generated indices, the parameter table, each rise
phase's step function alone (a pose in, sensible targets out), batch invariance with different parameter rows
in one launch, and a short golden trajectory that a refactor must reproduce bit for bit."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import newton
import numpy as np
import pytest
import warp as wp

import crowdrise as cr
from crowdrise import humanoid
from crowdrise.kernels import common, indices
from crowdrise.kernels.controller import character_model
from crowdrise.kernels.measure import measure_character
from crowdrise.kernels.phase_crawl import crawl_model
from crowdrise.kernels.phase_lift import lift_height
from crowdrise.kernels.phase_push_up import push_up_start
from crowdrise.kernels.phase_roll import brace_targets, roll_step
from crowdrise.kernels.phase_tuck import tuck_legs
from crowdrise.kernels.support import BODY_DOF_COUNT, BODY_DOF_START, BODY_PARENT
from crowdrise.kernels.types import CharacterModel, RiseWork, vec31
from crowdrise.rise_params import RISE_PARAMETERS, RiseParam

GOLDEN = Path(__file__).parent / "data" / "golden_short.json"
P = {spec.name: spec.default for spec in RISE_PARAMETERS}
"""The table's defaults: the one-phase tests build their characters with rise_params="untuned"."""
DOF = {name: i for i, name in enumerate(cr.DOF_NAMES)}


# ------------------------------------------------------------------------------------------ generated indices
def test_generated_indices_match_their_sources():
    assert [d.name.lower() for d in indices.Dof] == list(cr.DOF_NAMES)
    assert [b.name.lower() for b in indices.Body] == list(cr.BODY_NAMES)
    assert [m.name.lower() for m in indices.Metric] == list(cr.METRIC_NAMES)
    assert [s.name.lower() for s in indices.Style] == list(cr.model.STYLE_NAMES)
    assert [p.name.lower() for p in RiseParam] == [spec.name for spec in RISE_PARAMETERS]
    for name in cr.BODY_NAMES:
        assert getattr(common, name.upper()) == cr.BODY_NAMES.index(name)
    assert common.COORD_COUNT == cr.CrowdModel.coord_count and common.QD_COUNT == cr.CrowdModel.qd_count
    # the Jacobian-transpose support walks the humanoid's own tree
    layout = humanoid.character_layout(cr.Morphology())
    assert len(layout.body_mass) == len(BODY_PARENT)
    assert list(BODY_PARENT) == list(humanoid.BODY_PARENT)
    assert sum(BODY_DOF_COUNT) == len(cr.DOF_NAMES)
    for b, name in enumerate(cr.BODY_NAMES[1:], start=1):
        first = cr.DOF_NAMES[BODY_DOF_START[b]]
        assert first.endswith(name[-2:]) or name in ("abdomen", "chest", "head"), (name, first)
    # left and right limbs are the same DoFs shifted by one stride
    for k in range(indices.ARM_DOFS):
        assert (
            cr.DOF_NAMES[indices.Dof.SHOULDER_FLEX_L + k].replace("_l", "_r")
            == cr.DOF_NAMES[indices.Dof.SHOULDER_FLEX_R + k]
        )
    for k in range(indices.LEG_DOFS):
        assert cr.DOF_NAMES[indices.Dof.HIP_FLEX_L + k].replace("_l", "_r") == cr.DOF_NAMES[indices.Dof.HIP_FLEX_R + k]


def test_every_rise_sub_phase_maps_to_a_paper_phase():
    for p in cr.RisePhase:
        assert cr.phase_label(p) != "none" or p == cr.RisePhase.NONE
    assert {cr.PAPER_PHASE[p] for p in cr.PAPER_PHASE} == {0, 1, 2}
    assert cr.phase_group(cr.RisePhase.TUCK) == cr.RisePhase.ROLLING
    assert cr.phase_group(cr.RisePhase.RISEN) == cr.RisePhase.STANDING


# ------------------------------------------------------------------------------------------ parameter table
def test_parameter_table_defaults_lie_in_their_ranges_and_have_units_and_meanings():
    names = [spec.name for spec in RISE_PARAMETERS]
    assert len(names) == len(set(names))
    for spec in RISE_PARAMETERS:
        assert spec.lo <= spec.default <= spec.hi, spec
        assert spec.lo < spec.hi, spec
        assert spec.unit and spec.meaning, spec


def test_rise_params_reject_unknown_names_and_out_of_range_values(tmp_path):
    with pytest.raises(ValueError, match="unknown rise parameter 'roll_speed'"):
        cr.RiseParams(roll_speed=1.0)
    with pytest.raises(ValueError, match=r"roll_timeout = 100.0: outside its range \[2.0, 12.0\] s"):
        cr.RiseParams(roll_timeout=100.0)
    good = tmp_path / "p.toml"
    good.write_text('[provenance]\ncommit = "x"\n[rise_params]\nroll_timeout = 8.0\n')
    assert cr.RiseParams.from_toml(good)["roll_timeout"] == 8.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[rise_params]\nlift_rate = -3.0\n")
    with pytest.raises(ValueError, match=r"bad.toml: \[rise_params\]: lift_rate = -3.0: outside"):
        cr.RiseParams.from_toml(bad)
    row = cr.RiseParams(lift_rate=1.1).row()
    assert row.dtype == np.float32 and row[RiseParam.LIFT_RATE] == np.float32(1.1)
    assert cr.RiseParams.from_row(row).changed() == {"lift_rate": float(np.float32(1.1))}


def test_builder_takes_rise_parameters_per_character():
    builder = cr.CrowdBuilder(rise=True, rise_params={"lift_rate": 0.9})
    builder.add_character()
    builder.add_character(position=(3.0, 0.0), rise_params={"lift_rate": 1.2})
    builder.add_character(position=(6.0, 0.0), rise_params=cr.RiseParams(crawl_timeout=10.0).row())
    with pytest.raises(ValueError, match="unknown rise parameter"):
        builder.add_character(rise_params={"nope": 1.0})
    rows = builder.finalize(device="cpu").rise_params.numpy()
    assert rows.shape == (3, len(RISE_PARAMETERS))
    np.testing.assert_allclose(rows[:, RiseParam.LIFT_RATE], [0.9, 1.2, P["lift_rate"]], rtol=1e-6)
    assert rows[2, RiseParam.CRAWL_TIMEOUT] == 10.0


# ------------------------------------------------------------------------------------------ one phase alone
def _lying(kind: str, n: int = 1):
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=False), rise=True, rise_params="untuned")
    for k in range(n):
        builder.add_character(position=(3.0 * k, 0.0), drop_height=0.05, lying=kind, seed=3 + k)
    model = builder.finalize(device="cpu")
    state = model.state()
    newton.eval_fk(model.physics, model.physics.joint_q, model.physics.joint_qd, state.physics)
    return model, state


@wp.kernel
def _roll_kernel(
    mdl: CharacterModel,
    mem: RiseWork,
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    attempt_time: float,
    out: wp.array2d[float],
):
    c = wp.tid()
    m = measure_character(c, mdl, body_q, body_qd)
    d = roll_step(c, mdl, mem, m, attempt_time, vec31())
    b = brace_targets(c, mdl, mem, vec31())
    for k in range(31):
        out[c, k] = d[k]
        out[c, 31 + k] = b[k]


@pytest.mark.parametrize("top", [0, 1])
def test_roll_step_leads_with_the_upper_side_and_twists_toward_it(top):
    """The roll's targets alone: during the prep the leading side's hip and knee fold (roll_prep_*) and the other
    leg is left alone; the spine twists with the leading side's sign; the lower arm goes overhead; braced, the
    leading arm takes the brace_lead pose."""
    model, state = _lying("supine")
    mem = state.rise
    mem.roll_top.assign(np.array([top], dtype=np.int32))
    out = wp.zeros((1, 62), dtype=float)
    args = [character_model(model), mem.work(), state.physics.body_q, state.physics.body_qd]
    wp.launch(_roll_kernel, dim=1, inputs=[*args, 0.5], outputs=[out])
    d = out.numpy()[0, :31]
    lead, other = ("l", "r") if top == 0 else ("r", "l")
    sign = 1.0 if top == 0 else -1.0
    assert d[DOF[f"hip_flex_{lead}"]] == pytest.approx(P["roll_prep_hip"])
    assert d[DOF[f"knee_{lead}"]] == pytest.approx(P["roll_prep_knee"])
    assert d[DOF[f"hip_flex_{other}"]] == 0.0 and d[DOF[f"knee_{other}"]] == 0.0
    assert d[DOF[f"shoulder_flex_{other}"]] == pytest.approx(P["roll_low_shoulder"])
    assert d[DOF["lumbar_twist"]] == pytest.approx(sign * P["roll_lumbar_twist"])
    assert d[DOF["neck_twist"]] == pytest.approx(sign * P["roll_neck_twist"])
    brace = out.numpy()[0, 31:]
    assert brace[DOF[f"shoulder_flex_{lead}"]] == pytest.approx(P["brace_lead_shoulder"])
    assert brace[DOF[f"elbow_{lead}"]] == pytest.approx(P["brace_lead_elbow"])
    assert brace[DOF[f"shoulder_flex_{other}"]] == pytest.approx(P["brace_low_shoulder"])
    # after the prep the leading leg bridges (no progress yet: the body is still on its back)
    wp.launch(_roll_kernel, dim=1, inputs=[*args, 2.0], outputs=[out])
    d = out.numpy()[0, :31]
    assert d[DOF[f"hip_flex_{lead}"]] == pytest.approx(P["roll_bridge_hip"])
    assert d[DOF[f"knee_{lead}"]] == pytest.approx(P["roll_bridge_knee"])


@wp.kernel
def _push_start_kernel(
    mdl: CharacterModel, mem: RiseWork, body_q: wp.array[wp.transform], body_qd: wp.array[wp.spatial_vector]
):
    c = wp.tid()
    m = measure_character(c, mdl, body_q, body_qd)
    push_up_start(c, mdl, mem, m, 4, body_q)  # from RESTING


def test_push_up_start_sends_the_hands_beside_the_shoulders():
    """A prone body's push-up: both hands start a swing to ground points push_hand_out outside the shoulders
    and push_hand_back behind them; the feet are planted where they are; the rise heading points along the body
    toward the head."""
    model, state = _lying("prone")
    mem = state.rise
    wp.launch(
        _push_start_kernel,
        dim=1,
        inputs=[character_model(model), mem.work(), state.physics.body_q, state.physics.body_qd],
    )
    q = state.physics.body_q.numpy().reshape(14, 7)
    h = mem.heading.numpy()[0]
    assert abs(np.linalg.norm(h) - 1.0) < 1e-5 and abs(h[2]) < 1e-6
    head_dir = q[cr.BODY_NAMES.index("head"), :2] - q[0, :2]
    assert np.dot(h[:2], head_dir) > 0.0
    goals = mem.limb_target.numpy()[0]
    assert (mem.limb_mode.numpy()[0] == [1, 1, 2, 2]).all()
    assert np.allclose(goals[:2, 2], 0.0)
    lat = np.cross([0.0, 0.0, 1.0], h)
    width = np.dot(goals[0] - goals[1], lat)
    shoulder_width = 2.0 * model.character_limb_length.numpy()[0, cr.humanoid.LIMB_LENGTH_NAMES.index("shoulder_y")]
    assert width == pytest.approx(shoulder_width + 2.0 * P["push_hand_out"], abs=0.03)
    np.testing.assert_allclose(goals[2], q[cr.BODY_NAMES.index("foot_l"), :3], atol=1e-6)


@wp.kernel
def _tuck_kernel(mdl: CharacterModel, tk: wp.array[float], out: wp.array2d[float]):
    i = wp.tid()
    d, left_down = tuck_legs(0, mdl, tk[i], vec31())
    for k in range(31):
        out[i, k] = d[k]
    out[i, 31] = left_down


def test_tuck_legs_go_from_kneeling_through_knee_up_to_foot_down():
    """The tuck's leg schedule alone: kneeling at the start, the right leg first; both feet down (tuck_down_*)
    once the step clock has run the two swings; the left leg's foot-down progress is what starts phase 2."""
    builder = cr.CrowdBuilder(rise=True, rise_params="untuned")
    builder.add_character()
    model = builder.finalize(device="cpu")
    t_down = P["tuck_t0"] + P["tuck_gap"] + 2.0 * P["tuck_swing"]
    clocks = wp.array([0.0, P["tuck_t0"] + P["tuck_swing"], t_down + 0.01], dtype=float)
    out = wp.zeros((3, 32), dtype=float)
    wp.launch(_tuck_kernel, dim=3, inputs=[character_model(model), clocks], outputs=[out])
    o = out.numpy()
    for side in ("l", "r"):
        assert o[0, DOF[f"hip_flex_{side}"]] == pytest.approx(P["tuck_kneel_hip"])
        assert o[0, DOF[f"knee_{side}"]] == pytest.approx(P["tuck_kneel_knee"])
        assert o[2, DOF[f"hip_flex_{side}"]] == pytest.approx(P["tuck_down_hip"])
        assert o[2, DOF[f"knee_{side}"]] == pytest.approx(P["tuck_down_knee"])
        assert o[2, DOF[f"ankle_flex_{side}"]] == pytest.approx(P["tuck_down_ankle"], abs=1e-5)
    # mid-schedule the right knee is up and folded (nominal girth: no clearance cut), the left just behind it
    assert o[1, DOF["knee_r"]] == pytest.approx(P["tuck_up_knee"], abs=1e-4)
    assert o[1, DOF["knee_l"]] < o[1, DOF["knee_r"]]
    assert o[0, 31] == 0.0 and o[2, 31] == 1.0


@wp.kernel
def _crawl_model_kernel(
    mdl: CharacterModel,
    mem: RiseWork,
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    feet: wp.vec3,
    out: wp.array[wp.vec3],
):
    m = measure_character(0, mdl, body_q, body_qd)
    cm, _to_feet = crawl_model(0, mdl, mem, m, feet)
    out[0] = cm


def test_crawl_model_keeps_the_point_mass_within_the_telescopic_limbs():
    """Phase 1's low-dimensional model (eq. 1): whatever its goal, the point mass ends within [min, max] of every
    planted limb (the primary constraints win over the goal over the feet)."""
    model, state = _lying("prone")
    mem = state.rise
    lim = model.character_limb_length.numpy()[0]
    names = cr.humanoid.LIMB_LENGTH_NAMES
    leg = lim[names.index("thigh")] + lim[names.index("shin")]
    hands = np.array([[0.5, 0.2, 0.0], [0.5, -0.2, 0.0]])
    feet = np.array([[-0.4, 0.1, 0.08], [-0.4, -0.1, 0.08]])
    mem.limb_target.assign(np.concatenate([hands, feet])[None].astype(np.float32))
    mem.limb_mode.assign(np.array([[2, 2, 2, 2]], dtype=np.int32))
    mem.heading.assign(np.array([[1.0, 0.0, 0.0]], dtype=np.float32))
    mem.pelvis_cmd.assign(np.array([[0.0, 0.0, 0.3]], dtype=np.float32))
    out = wp.zeros(1, dtype=wp.vec3)
    args = [character_model(model), mem.work(), state.physics.body_q, state.physics.body_qd]
    wp.launch(_crawl_model_kernel, dim=1, inputs=[*args, wp.vec3(-0.3, 0.0, 0.08)], outputs=[out])
    cm = out.numpy()[0]
    for f in feet:
        d = np.linalg.norm(cm - f)
        assert P["crawl_leg_min"] * leg - 1e-3 <= d <= P["crawl_leg_max"] * leg + 1e-3, d
    assert cm[2] >= lim[names.index("ankle_height")] + P["crawl_min_height"] - 1e-6


@wp.kernel
def _lift_height_kernel(
    mdl: CharacterModel,
    mem: RiseWork,
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    support: wp.array[float],
    err: wp.array[wp.vec3],
    out: wp.array[float],
):
    i = wp.tid()
    m = measure_character(0, mdl, body_q, body_qd)
    m.support = support[i]
    out[i] = lift_height(0, mdl, mem, m, err[i], err[i][0], 1.0, 0.01)


def test_lift_rises_only_with_the_com_over_the_feet():
    """Phase 2's height servo alone: the pelvis goal rises at lift_rate x speed while the CoM is inside the feet
    and near the soles' centre; with the CoM outside the feet, or far ahead of the soles, it holds."""
    builder = cr.CrowdBuilder(rise=True, rise_params="untuned")
    builder.add_character()
    model = builder.finalize(device="cpu")
    state = model.state()
    newton.eval_fk(model.physics, model.physics.joint_q, model.physics.joint_qd, state.physics)
    mem = state.rise
    z0 = 0.5
    mem.pelvis_cmd.assign(np.array([[0.0, 0.0, z0]], dtype=np.float32))
    mem.heading.assign(np.array([[1.0, 0.0, 0.0]], dtype=np.float32))
    support = wp.array([-0.05, 0.05, -0.05], dtype=float)
    err = wp.array([[0.02, 0.0, 0.0], [0.02, 0.0, 0.0], [0.3, 0.0, 0.0]], dtype=wp.vec3)
    out = wp.zeros(3, dtype=float)
    args = [character_model(model), mem.work(), state.physics.body_q, state.physics.body_qd]
    wp.launch(_lift_height_kernel, dim=3, inputs=[*args, support, err], outputs=[out])
    z = out.numpy()
    assert z[0] == pytest.approx(z0 + P["lift_rate"] * 1.0 * 0.01, rel=1e-5)
    assert z[1] == pytest.approx(z0) and z[2] == pytest.approx(z0)


# ------------------------------------------------------------------------------------------ batch invariance
def _prone_run(rows: list[dict], seconds: float = 2.5):
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=False), seed=2, rise=True)
    for row in rows:
        builder.add_character(position=(0.0, 0.0), drop_height=0.05, lying="prone", seed=21, rise_params=row)
    sim = cr.CrowdSimulator(builder.finalize(device="cpu"))
    phases = []
    for _ in range(round(seconds * sim.model.physics_config.fps)):
        sim.step_frame()
        phases.append(sim.phases().copy())
    return sim.body_transforms(), np.array(phases)


def test_characters_with_different_parameter_rows_in_one_launch_behave_as_each_alone():
    """Batch invariance with heterogeneous parameters: the same prone body twice in one crowd (separate worlds),
    one with the defaults and one with a wider, slower push-up, gives each the trajectory it has alone with its
    own row; the two differ (the parameters reach the kernels per character)."""
    other = {"push_hand_out": 0.35, "push_pelvis_rate": 0.3, "push_arm_ext": 0.9}
    q_both, ph_both = _prone_run([{}, other])
    q_a, ph_a = _prone_run([{}])
    q_b, ph_b = _prone_run([other])
    np.testing.assert_array_equal(q_both[0], q_a[0])
    np.testing.assert_array_equal(q_both[1], q_b[0])
    np.testing.assert_array_equal(ph_both[:, 0], ph_a[:, 0])
    np.testing.assert_array_equal(ph_both[:, 1], ph_b[:, 0])
    assert np.abs(q_a[0] - q_b[0]).max() > 1e-3


# ------------------------------------------------------------------------------------------ golden trajectory
def golden_short_digests() -> list[str]:
    """Digest every 20th frame of a 3 s, 4-character rise (prone, supine, side, crouched) and of its phases, with
    the table's defaults (the controller's arithmetic, not the shipped tuning)."""
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=False), seed=4, rise=True, rise_params="untuned")
    for k, kind in enumerate(("prone", "supine", "side")):
        builder.add_character(position=(3.0 * k, 0.0), heading=0.4 * k, drop_height=0.05, lying=kind, seed=30 + k)
    crouch = {"hip_flex_l": 1.9, "hip_flex_r": 1.9, "knee_l": 1.6, "knee_r": 1.6, "ankle_flex_l": 0.43}
    builder.add_character(position=(9.0, 0.0), pose=crouch | {"ankle_flex_r": 0.43}, start_phase="lifting")
    sim = cr.CrowdSimulator(builder.finalize(device="cpu"))
    digests = []
    for f in range(180):
        sim.step_frame()
        if f % 20 == 19:
            h = hashlib.sha256(sim.body_transforms().astype(np.float32).tobytes())
            h.update(sim.phases().astype(np.int32).tobytes())
            digests.append(h.hexdigest()[:16])
    return digests


def test_short_golden_trajectory_is_reproduced_bit_for_bit():
    """Body transforms and phases of a short rise match the committed digests exactly (CPU). A change that
    alters the physics or the controller's arithmetic fails here; regenerate the file only for a change that is
    meant to alter behaviour (``python -m tests.test_controller_modules``)."""
    ref = json.loads(GOLDEN.read_text())["digests"]
    assert golden_short_digests() == ref


if __name__ == "__main__":
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps({"what": "golden_short_digests()", "digests": golden_short_digests()}, indent=1))
    print(f"wrote {GOLDEN}")
