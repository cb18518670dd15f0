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
        gif_scale=2,
        png_every=None,
        png_times=(0.0, 0.25),
    )
    w.write_chunk(frames[:5], q[:5], phase[:5])
    w.write_chunk(frames[5:], q[5:], phase[5:])
    out = w.finish()
    assert [p.name for p in w.pngs] == ["preview_000000.png", "preview_000008.png"]
    assert out["mp4"].stat().st_size > 1000
    gif = Image.open(out["gif"])
    assert gif.size == (100, 48) and gif.n_frames == 4  # the 3D view halved, the panel kept 40 px wide
    # both play at the rate their frames were sampled at (real speed): 30 fps / stride 3 = 10 fps, stride 2 = 15 fps
    assert gif.info["duration"] == pytest.approx(100.0)
    import imageio

    with imageio.get_reader(out["mp4"], format="FFMPEG") as reader:
        assert reader.get_meta_data()["fps"] == pytest.approx(15.0)
    assert w.frames_rendered == 8  # frames 0, 2, ..., 10 for the MP4, 3 and 9 for the GIF: each rendered once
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


def test_phase_colors_and_legend_cover_every_phase():
    """Every phase has a colour and a legend row named by phase_label; values no group covers are grey."""
    from crowdrise.model import phase_label
    from crowdrise.preview import PHASE_COLORS, UNKNOWN_COLOR, legend_entries, phase_color

    phases = [p for p in RisePhase if p != RisePhase.NONE]
    assert set(PHASE_COLORS) == set(RisePhase)
    rows = legend_entries()
    assert sorted(v for _, _, values in rows for v in values) == sorted(int(p) for p in phases)
    assert {label for label, _, _ in rows} == {phase_label(p) for p in phases}
    assert len({color for _, color, _ in rows}) == len(rows)  # sub-phases get their own shade
    assert phase_color(RisePhase.FALLING) == "#e53935"  # red: the tests below look for it
    assert phase_color(999) == UNKNOWN_COLOR


def _scene_box_ok(renderer, q, phase=None):
    """Whether every mesh vertex of every frame projects inside the 3D view (left of the panel)."""
    w, h = renderer.scene_size
    for k in range(len(q)):
        keep = slice(None)
        if phase is not None:
            live = np.repeat(phase[k] != RisePhase.QUARANTINED, 14)
            keep = live[renderer._vertex_body]
        px = renderer.project(renderer._world_points(q[k])[keep])
        if not (np.isfinite(px).all() and (px[:, 0] >= 0).all() and (px[:, 0] < w).all()):
            return False
        if not ((px[:, 1] >= 0).all() and (px[:, 1] < h).all()):
            return False
    return True


def test_camera_frames_the_whole_run(tmp_path):
    """The writer fits the camera to every frame it keeps: a crowd that spreads and drifts stays inside the 3D
    view for the whole run (none of it under the side panel), a character parked far away in quarantine is left
    out, and the crowd still fills a good part of the view."""
    from crowdrise.preview import PreviewRenderer, PreviewWriter

    model = make_fake_model(6, fps=30.0)
    frames, q, phase = make_synthetic_recording(model, frames=30)
    q[..., 0] += np.linspace(0.0, 1.0, 30)[:, None, None] * np.arange(6)[None, :, None] * 1.5  # spreading out
    q[..., 1] -= np.linspace(0.0, 3.0, 30)[:, None, None]
    phase[20:, 5] = RisePhase.QUARANTINED
    q[20:, 5, :, 0] -= 1000.0  # parked, as freeze_quarantined does
    r = PreviewRenderer(model, (320, 180))
    w = PreviewWriter(model, tmp_path, renderer=r, video_fps=10, gif_fps=None, png_every=None)
    w.write_chunk(frames, q, phase)
    assert w.frames_pending == 10 and w.frames_rendered == 0  # kept until the end, then framed
    w.finish()
    assert w.frames_rendered == 10
    assert r.scene_size[0] < r.size[0]  # the panel takes the right-hand side
    assert _scene_box_ok(r, q[::3], phase[::3])
    live = r._world_points(q[0])[r._vertex_body < 5 * 14]
    px = r.project(live)
    spread = np.ptp(px[:, 0]) + np.ptp(r.project(r._world_points(q[27])[r._vertex_body < 5 * 14])[:, 0])
    assert spread > 0.5 * r.scene_size[0]  # not zoomed out to the parking spot
    r.close()


def test_panel_shows_phase_counts_outside_the_scene():
    """The side panel is drawn right of the 3D view, and its content follows the phases."""
    from crowdrise.preview import PreviewRenderer

    model = make_fake_model(3)
    r = PreviewRenderer(model, (480, 270), title="t")
    q = rest_body_q(model)
    standing = r.render_frame(q, np.full(3, RisePhase.STANDING), 0.0)
    down = r.render_frame(q, np.array([RisePhase.FALLING, RisePhase.RESTING, RisePhase.STANDING]), 1.0)
    sw = r.scene_size[0]
    diff = np.abs(standing.astype(int) - down.astype(int)).max(axis=2) > 30
    assert diff[:, sw:].any()  # counts, tallies and chart changed in the panel
    state = r.panel_state(np.array([RisePhase.STANDING, RisePhase.RESTING, RisePhase.STANDING]), 2.0)
    assert state["tallies"] == (2, 1, 1)  # on their feet, down, back up after being down
    r.close()


def test_writer_streams_past_its_buffer(tmp_path):
    """Past max_buffer_bytes the kept frames are rendered (camera fit to them) and later ones as they come."""
    from crowdrise.preview import PreviewRenderer, PreviewWriter

    model = make_fake_model(2, fps=30.0)
    frames, q, phase = make_synthetic_recording(model, frames=24)
    w = PreviewWriter(
        model,
        tmp_path,
        renderer=PreviewRenderer(model, (160, 96)),
        video_fps=10,
        gif_fps=None,
        png_every=None,
        max_buffer_bytes=3 * q[0].nbytes,
    )
    w.write_chunk(frames[:12], q[:12], phase[:12])
    assert w.frames_pending == 0 and w.frames_rendered == 4  # frames 0, 3, 6, 9: over the budget at the 4th
    w.write_chunk(frames[12:], q[12:], phase[12:])
    assert w.frames_rendered == 8
    assert w.finish()["mp4"].stat().st_size > 500
