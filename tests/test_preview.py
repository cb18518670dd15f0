"""Off-screen preview rendering, the preview writer, plots, and one short end-to-end run of the real simulator."""

import numpy as np
import pytest
from conftest import make_fake_model, make_synthetic_recording

from crowdrise.model import RisePhase
from crowdrise.recorder import rest_body_q

pv = pytest.importorskip("pyvista")


@pytest.fixture(scope="module")
def renderer():
    from crowdrise.preview import PreviewRenderer

    r = PreviewRenderer(make_fake_model(3), size=(320, 200))
    yield r
    r.close()


def test_render_shows_characters(renderer):
    q = rest_body_q(renderer.model)
    phase = np.array([RisePhase.STANDING, RisePhase.FALLING, RisePhase.RESTING])
    img = renderer.render_frame(q, phase, 1.0)
    assert img.shape == (200, 320, 3) and img.dtype == np.uint8
    assert img.std() > 5
    renderer.characters_actor.SetVisibility(False)
    renderer.shadow_actor.SetVisibility(False)
    empty = renderer.render_frame(q, phase, 1.0)
    renderer.characters_actor.SetVisibility(True)
    renderer.shadow_actor.SetVisibility(True)
    changed = np.abs(img.astype(int) - empty.astype(int)).max(axis=2) > 30
    assert changed.mean() > 0.01  # the characters cover a visible part of the frame
    # phase colours: a falling (red) character puts strongly red pixels in the image
    red = (img[..., 0] > 150) & (img[..., 1] < 90) & (img[..., 2] < 90)
    assert red.sum() > 20
    # the mesh follows the poses: moving everyone changes the image
    moved = q.copy()
    moved[:, :, 0] += 0.4
    assert np.abs(renderer.render_frame(moved, phase, 1.1).astype(int) - img).max() > 30


def test_preview_writer_outputs(tmp_path):
    from PIL import Image

    from crowdrise.preview import PreviewRenderer, PreviewWriter

    model = make_fake_model(2, fps=30.0)
    frames, q, phase = make_synthetic_recording(model, frames=12)
    w = PreviewWriter(
        model,
        tmp_path,
        renderer=PreviewRenderer(model, (160, 96)),
        video_fps=15,
        gif_fps=10,
        gif_width=80,
        png_every=None,
        png_times=(0.0, 0.25),
    )
    w.write_chunk(frames[:5], q[:5], phase[:5])
    w.write_chunk(frames[5:], q[5:], phase[5:])
    out = w.finish()
    assert [p.name for p in w.pngs] == ["preview_000000.png", "preview_000008.png"]
    assert out["mp4"].stat().st_size > 1000
    gif = Image.open(out["gif"])
    assert gif.size == (80, 48) and gif.n_frames == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["preview.mp4", "preview.gif", *[p.name for p in w.pngs]]
    )


def test_plots(tmp_path):
    from crowdrise.plots import plot_phase_timeline, plot_success_by_height, plot_time_to_stand

    model = make_fake_model(6)
    _, _, phase = make_synthetic_recording(model, frames=40)
    times = np.arange(40) / 30.0
    metrics = {
        "time_fallen": np.array([0.2, 0.3, -1, 0.5, 0.1, 0.4]),
        "time_stood": np.array([2.0, -1, -1, 3.0, 1.5, 2.2]),
    }
    paths = [
        plot_phase_timeline(tmp_path / "timeline.png", phase, times),
        plot_time_to_stand(tmp_path / "stand.png", metrics),
        plot_success_by_height(tmp_path / "height.png", metrics, model.morphologies),
    ]
    for p in paths:
        assert p.stat().st_size > 2000


def test_real_simulation_end_to_end(tmp_path):
    import warp as wp

    import crowdrise as cr
    from crowdrise.export_usd import UsdWriter, validate_stage
    from crowdrise.preview import PreviewRenderer, PreviewWriter
    from crowdrise.recorder import FrameRecorder, PhaseHistory
    from crowdrise.report import write_metrics

    wp.config.quiet = True
    b = cr.CrowdBuilder(seed=3)
    b.add_character(position=(0.0, 0.0))
    b.add_character(position=(1.5, 0.0), drop_height=0.8)
    model = b.finalize("cpu")
    sim = cr.CrowdSimulator(model)
    usd = UsdWriter(tmp_path / "crowd.usd", model)
    preview = PreviewWriter(
        model, tmp_path, renderer=PreviewRenderer(model, (256, 160)), png_times=(0.1,), gif_fps=None
    )
    history = PhaseHistory()
    rec = FrameRecorder(model, sim, chunk_frames=4, sinks=[usd, preview, history])
    poses = []
    for _ in range(10):
        sim.step_frame()
        rec.record()
        poses.append(sim.body_transforms())
    rec.flush()
    usd.finish(sim.metrics())
    preview.finish()
    write_metrics(tmp_path, model, sim.metrics(), {"duration": sim.time}, final_phase=sim.phases())
    assert history.phases.shape == (10, 2)
    assert validate_stage(tmp_path / "crowd.usd") == []
    from pxr import Usd, UsdGeom, UsdSkel

    stage = Usd.Stage.Open(str(tmp_path / "crowd.usd"))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 10.0)
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/World/Characters/char_00001"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    query = cache.GetSkelQuery(UsdSkel.Skeleton(root.GetPrim().GetChild("Skeleton")))
    head = np.array(query.ComputeJointWorldTransforms(UsdGeom.XformCache(10))[3])[3, :3]
    np.testing.assert_allclose(head, poses[-1][1, 3, 0:3], atol=1e-4)
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "preview.mp4").exists() and preview.pngs
