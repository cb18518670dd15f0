"""USD export (both layouts), validation, atomic writes, the recorder and the metrics report."""

import csv
import itertools
import json
import os

import numpy as np
import pytest
from conftest import make_fake_model, make_synthetic_recording

from crowdrise.export_usd import UsdWriter, joint_local_transforms, shape_mesh, validate_stage
from crowdrise.humanoid import BODY_NAMES, Morphology, character_layout
from crowdrise.model import RisePhase
from crowdrise.recorder import FrameRecorder, PhaseHistory, rest_body_q

pxr = pytest.importorskip("pxr")
from pxr import Sdf, Usd, UsdGeom, UsdSkel  # noqa: E402

TIMES = (0, 3, 7, 10, 14, 15, 22, 29)


def quat_matrix(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def gf_to_rt(m):
    """USD row-vector matrix -> (R, t) with p_world = R p + t."""
    a = np.array(m, dtype=np.float64)
    return a[:3, :3].T, a[3, :3]


def write(path, model, recording, layout, split=(0, 9, 30), metrics=None):
    frames, q, phase = recording
    w = UsdWriter(path, model, layout=layout)
    for a, b in itertools.pairwise(split):
        w.write_chunk(frames[a:b], q[a:b], phase[a:b])
    w.finish(metrics)
    return w


def assert_pose(r, t, pose):
    np.testing.assert_allclose(t, pose[0:3], atol=1e-4)
    np.testing.assert_allclose(r, quat_matrix(pose[3:7].astype(np.float64)), atol=1e-4)


def test_shape_meshes_closed_and_outward():
    layout = character_layout(Morphology())
    for shape in layout.shapes:
        pts, tris = shape_mesh(shape)
        p = pts.astype(np.float64) - np.asarray(shape.center)
        vol = np.einsum("ij,ij->i", p[tris[:, 0]], np.cross(p[tris[:, 1]], p[tris[:, 2]])).sum() / 6.0
        assert vol > 0.7 * shape.volume  # positive: outward winding; close to the analytic volume
        assert vol <= shape.volume * 1.0001
        # closed: every edge is shared by exactly two triangles
        edges = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert np.all(counts == 2)


def test_joint_local_transforms_compose_back(recording):
    _, q, _ = recording
    lt, lr = joint_local_transforms(q[4])
    from crowdrise.humanoid import body_parent_index

    parent = body_parent_index()
    for c in range(q.shape[1]):
        world = {}
        for b, p in enumerate(parent):
            r_local = quat_matrix(lr[c, b])
            if p < 0:
                world[b] = (r_local, lt[c, b])
            else:
                rp, tp = world[p]
                world[b] = (rp @ r_local, rp @ lt[c, b] + tp)
            assert_pose(*world[b], q[4, c, b])


@pytest.mark.parametrize("ext", [".usd", ".usda"])
def test_skel_roundtrip(tmp_path, fake_model, recording, ext):
    path = tmp_path / f"crowd{ext}"
    metrics = {"time_fallen": np.array([1.5, -1.0, 2.0]), "attempts": np.array([1, 0, 2])}
    write(path, fake_model, recording, "skel", metrics=metrics)
    _frames, q, phase = recording
    assert validate_stage(path) == []
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == 30.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 29.0)
    cache = UsdSkel.Cache()
    for c in range(fake_model.character_count):
        root = UsdSkel.Root(stage.GetPrimAtPath(f"/World/Characters/char_{c:05d}"))
        cache.Populate(root, Usd.PrimDefaultPredicate)
        skel_query = cache.GetSkelQuery(UsdSkel.Skeleton(root.GetPrim().GetChild("Skeleton")))
        assert list(skel_query.GetJointOrder())[2] == "pelvis/abdomen/chest"
        binding = cache.ComputeSkelBinding(root, skel_query.GetSkeleton(), Usd.PrimDefaultPredicate)
        skinning = {q_.GetPrim().GetName(): q_ for q_ in binding.GetSkinningTargets()}
        assert len(skinning) == 14
        phase_attr = root.GetPrim().GetAttribute("crowdrise:phase")
        for t in TIMES:
            xforms = skel_query.ComputeJointWorldTransforms(UsdGeom.XformCache(t))
            for b in range(14):
                assert_pose(*gf_to_rt(xforms[b]), q[t, c, b])
            assert phase_attr.Get(t) == phase[t, c]
            # The rigidly bound mesh of the chest follows the chest body.
            sq = skinning["chest"]
            pts = np.array(sq.GetPrim().GetAttribute("points").Get(t))
            skinned = pxr.Vt.Vec3fArray.FromNumpy(pts.astype(np.float32))
            assert sq.ComputeSkinnedPoints(skel_query.ComputeSkinningTransforms(t), skinned, t)
            expected = pts @ quat_matrix(q[t, c, 2, 3:7].astype(np.float64)).T + q[t, c, 2, 0:3]
            np.testing.assert_allclose(np.array(skinned), expected, atol=2e-4)
        assert root.GetPrim().GetAttribute("crowdrise:time_fallen").Get() == pytest.approx(metrics["time_fallen"][c])
        assert root.GetPrim().GetAttribute("crowdrise:morphology:height").Get() == pytest.approx(
            fake_model.morphologies[c].height
        )
    # Posed: the animation differs from the rest pose at several time codes.
    rest = rest_body_q(fake_model)
    for t in (3, 14, 22):
        assert np.abs(q[t, :, :, 0:3] - rest[:, :, 0:3]).max() > 0.05


def test_rigid_roundtrip(tmp_path, fake_model, recording):
    path = tmp_path / "crowd_rigid.usdc"
    write(path, fake_model, recording, "rigid", split=(0, 1, 17, 30))
    _frames, q, _phase = recording
    assert validate_stage(path) == []
    stage = Usd.Stage.Open(str(path))
    for c in range(fake_model.character_count):
        for b, name in enumerate(BODY_NAMES):
            prim = UsdGeom.Xformable(stage.GetPrimAtPath(f"/World/Characters/char_{c:05d}/{name}"))
            for t in TIMES:
                assert_pose(*gf_to_rt(prim.ComputeLocalToWorldTransform(t)), q[t, c, b])
    cube = UsdGeom.Cube(stage.GetPrimAtPath("/World/Characters/char_00000/pelvis/Geom"))
    bound = UsdGeom.BBoxCache(0, ["default"]).ComputeLocalBound(cube.GetPrim()).ComputeAlignedRange()
    np.testing.assert_allclose(np.array(bound.GetSize()), 2 * np.array(fake_model.layouts[0].shapes[0].size), atol=1e-5)


def test_unchanged_frames_are_skipped_but_held(tmp_path, fake_model, recording):
    path = tmp_path / "skip.usda"
    write(path, fake_model, recording, "skel")
    _, q, _ = recording
    stage = Usd.Stage.Open(str(path))
    times = {
        c: stage.GetPrimAtPath(f"/World/Characters/char_{c:05d}/Animation").GetAttribute("rotations").GetTimeSamples()
        for c in range(3)
    }
    assert len(times[0]) == 30
    # still on frames 5..14: samples 0..5, the held value again at 14, then 15..29
    assert times[1] == [*range(6), 14, *range(15, 30)]
    # still from frame 8 to the end: the last frame is still written
    assert times[2] == [*range(9), 29]
    attr = UsdSkel.Animation(stage.GetPrimAtPath("/World/Characters/char_00001/Animation")).GetTranslationsAttr()
    held = np.array(attr.Get(10))
    np.testing.assert_allclose(held, joint_local_transforms(q[10, 1])[0], atol=1e-5)


def test_broken_stage_is_flagged(tmp_path, fake_model, recording):
    path = tmp_path / "ok.usda"
    write(path, fake_model, recording, "skel")
    layer = Sdf.Layer.FindOrOpen(str(path))
    layer.ClearDefaultPrim()
    layer.pseudoRoot.ClearInfo("upAxis")
    layer.pseudoRoot.ClearInfo("metersPerUnit")
    layer.Export(str(tmp_path / "broken.usda"))
    errors = validate_stage(tmp_path / "broken.usda")
    text = "\n".join(errors)
    assert "defaultPrim" in text and "upAxis" in text and "metersPerUnit" in text


def test_abort_leaves_no_file(tmp_path, fake_model, recording):
    frames, q, phase = recording
    path = tmp_path / "aborted.usd"
    w = UsdWriter(path, fake_model)
    w.write_chunk(frames[:5], q[:5], phase[:5])
    assert not path.exists()
    w.abort()
    assert list(tmp_path.iterdir()) == []
    # an existing file survives an interrupted run untouched
    path.write_text("previous")
    with pytest.raises(KeyboardInterrupt), UsdWriter(path, fake_model) as w2:
        w2.write_chunk(frames[:5], q[:5], phase[:5])
        raise KeyboardInterrupt
    assert path.read_text() == "previous"
    assert [p.name for p in tmp_path.iterdir()] == ["aborted.usd"]


def test_recorder_chunks_and_sinks():
    import warp as wp

    model = make_fake_model(2)
    frames, q, phase = make_synthetic_recording(model, frames=11)
    state = type("S", (), {})()
    state.physics = type("P", (), {})()
    state.physics.body_q = wp.zeros(2 * 14, dtype=wp.transform, device="cpu")
    state.phase = wp.zeros(2, dtype=wp.int32, device="cpu")
    got = []
    history = PhaseHistory()
    rec = FrameRecorder(model, lambda: state, chunk_frames=4, sinks=[lambda *a: got.append(a), history])
    for f in range(11):
        state.physics.body_q.assign(q[f].reshape(-1, 7))
        state.phase.assign(phase[f])
        rec.record(f)
    assert [len(g[0]) for g in got] == [4, 4]
    rec.flush()
    assert [len(g[0]) for g in got] == [4, 4, 3]
    np.testing.assert_array_equal(np.concatenate([g[0] for g in got]), frames)
    np.testing.assert_array_equal(np.concatenate([g[1] for g in got]), q)
    np.testing.assert_array_equal(np.concatenate([g[2] for g in got]), phase)
    np.testing.assert_array_equal(history.phases, phase)


def test_metrics_report_roundtrip(tmp_path, fake_model):
    from crowdrise.report import write_metrics

    metrics = {
        "time_fallen": np.array([0.5, -1.0, 1.0]),
        "time_rested": np.array([1.5, -1.0, 2.5]),
        "time_stood": np.array([4.0, -1.0, -1.0]),
        "attempts": np.array([1.0, 0.0, 2.0]),
        "peak_torque_ratio": np.array([0.8, 0.3, 1.0]),
        "balanced_time": np.array([5.0, 6.0, 1.0]),
        "rise_time": np.array([2.5, -1.0, -1.0]),
        "support_slip": np.array([0.01, 0.0, 0.2]),
        "limit_violation_time": np.array([0.0, 0.0, 0.1]),
    }
    json_path, csv_path = write_metrics(tmp_path, fake_model, metrics, summary_extra={"duration": 6.0})
    data = json.loads(json_path.read_text())
    chars = data["characters"]
    assert len(chars) == 3
    assert chars[0]["time_to_rest"] == pytest.approx(1.0)
    assert chars[0]["time_to_stand"] == pytest.approx(2.5)  # from coming to rest (1.5 s) to standing (4.0 s)
    assert chars[0]["success"] is True
    assert chars[1]["time_fallen"] is None and chars[1]["time_to_rest"] is None and chars[1]["success"] is None
    assert chars[2]["time_to_stand"] is None and chars[2]["success"] is False
    assert chars[0]["balanced_fraction"] == pytest.approx(5.0 / 6.0)
    summary = data["summary"]
    assert summary["characters"] == 3 and summary["fallen"] == 2 and summary["stood_up"] == 1
    assert summary["success_rate"] == pytest.approx(0.5)
    assert summary["duration"] == 6.0
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 and rows[1]["time_to_rest"] == "" and float(rows[0]["time_to_stand"]) == pytest.approx(2.5)
    assert float(rows[2]["height"]) == pytest.approx(fake_model.morphologies[2].height)
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]


def test_quarantined_character_is_hidden_and_left_out_of_the_ground(tmp_path, fake_model, recording):
    """A quarantined character is parked far away by the simulator: the USD hides it from its quarantine frame on
    (visible before) and the ground plane does not stretch out to the parking spot."""
    frames, q, phase = recording
    q, phase = q.copy(), phase.copy()
    q[12:, 2, :, 0] -= 1000.0  # parked at x ~ -1000 m, as freeze_quarantined does
    phase[12:, 2] = int(RisePhase.QUARANTINED)
    path = tmp_path / "quarantine.usda"
    write(path, fake_model, (frames, q, phase), "skel")
    stage = Usd.Stage.Open(str(path))
    img = UsdGeom.Imageable(stage.GetPrimAtPath("/World/Characters/char_00002"))
    assert img.ComputeVisibility(11) == UsdGeom.Tokens.inherited
    assert img.ComputeVisibility(12) == UsdGeom.Tokens.invisible
    assert img.ComputeVisibility(29) == UsdGeom.Tokens.invisible
    assert UsdGeom.Imageable(stage.GetPrimAtPath("/World/Characters/char_00001")).ComputeVisibility(20) == "inherited"
    ground = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Ground"))
    xs = np.array(ground.GetPointsAttr().Get())[:, 0]
    assert xs.min() > -100.0, f"ground reaches x = {xs.min():.0f} m"


def test_time_to_stand_counts_from_the_rest_that_led_to_the_stand():
    """Time to stand starts at the rest; one that stood without resting, or rested only after it stood (a later
    fall), counts from its fall; one that never stood has none."""
    from crowdrise.report import time_to_stand

    metrics = {
        "time_fallen": np.array([1.0, 1.0, 2.0, 1.0, -1.0]),
        "time_rested": np.array([3.0, -1.0, 9.0, 3.0, -1.0]),
        "time_stood": np.array([8.0, 2.5, 4.0, -1.0, -1.0]),
    }
    dt = time_to_stand(metrics)
    np.testing.assert_allclose(dt[:3], [5.0, 1.5, 2.0])
    assert np.isnan(dt[3:]).all()


def test_summary_says_who_is_still_down(fake_model):
    """The crowd summary counts the fallen, those who stood back up, their median time to stand from rest, and
    names the characters still down at the end by index and by phase label."""
    from crowdrise.model import phase_label
    from crowdrise.report import character_records, summarize

    model = make_fake_model(4)
    model.initial_phase = np.array([RisePhase.STANDING] * 3 + [RisePhase.CRAWLING])
    metrics = {
        "time_fallen": np.array([1.0, 1.0, 1.0, -1.0]),
        "time_rested": np.array([3.0, 4.0, 3.5, -1.0]),
        "time_stood": np.array([6.0, 10.0, -1.0, -1.0]),
    }
    final = np.array([RisePhase.STANDING, RisePhase.STANDING, RisePhase.SETTLING, RisePhase.STANDING])
    summary = summarize(character_records(model, metrics, final_phase=final))
    assert (summary["fallen"], summary["stood_up"]) == (3, 2)
    assert summary["median_time_to_stand"] == pytest.approx(4.5)  # 3.0 s and 6.0 s from rest
    assert summary["time_to_stand_range"] == pytest.approx([3.0, 6.0])
    assert summary["still_down"] == 1 and summary["still_down_characters"] == [2]
    assert summary["still_down_phases"] == {phase_label(RisePhase.SETTLING): 1}
    assert summary["standing_at_end"] == 3
    assert (summary["started_rising"], summary["started_rising_stood"]) == (1, 1)
