"""Off-screen preview rendering of a recorded crowd: PNG key frames, MP4 and GIF.

All characters' shapes are one merged triangle mesh whose points are updated in place each frame and whose
cells are coloured by the character's :class:`~crowdrise.model.RisePhase` (fixed categorical colours, with a
legend), plus a ground plane, cheap projected shadows and a text overlay with the time and phase counts.

``pyvista`` / ``imageio`` / ``PIL`` are imported lazily. Headless rendering uses EGL (Debian packages
``libegl1 libegl-mesa0 libgl1-mesa-dri``); ``VTK_DEFAULT_OPENGL_WINDOW`` is defaulted to ``vtkEGLRenderWindow``
before VTK loads.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from .export_usd import quat_rotate, shape_mesh
from .humanoid import BODY_NAMES
from .model import RisePhase

__all__ = ["PHASE_COLORS", "PreviewRenderer", "PreviewWriter"]

BODY_COUNT = len(BODY_NAMES)

PHASE_COLORS = {
    RisePhase.NONE: "#9e9e9e",
    RisePhase.STANDING: "#43a047",
    RisePhase.FALLING: "#e53935",
    RisePhase.SETTLING: "#fb8c00",
    RisePhase.RESTING: "#8e24aa",
    RisePhase.ROLLING: "#1e88e5",
    RisePhase.CRAWLING: "#00acc1",
    RisePhase.LIFTING: "#fdd835",
    RisePhase.QUARANTINED: "#212121",
}
"""Fixed colour of each rise phase (hex RGB)."""

_LIGHT_DIR = np.array([0.35, 0.25, -1.0]) / np.linalg.norm([0.35, 0.25, -1.0])
"""Direction the shadow-casting light travels (down, slightly toward +X/+Y)."""


def _import_pyvista():
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    return pv


class PreviewRenderer:
    """Renders crowd frames off screen into RGB images.

    Args:
        model: The :class:`~crowdrise.model.CrowdModel` (its ``layouts`` give the shapes).
        size: Image (width, height) [pixels].
        shadows: Draw shapes flattened onto the ground along the light direction, in dark grey.
        segments: Tessellation of capsules and spheres.
        anti_aliasing: ``None`` (fastest), ``"fxaa"`` (cheap on GPUs; VTK's EGL/OSMesa builds fall back to SSAA),
            ``"ssaa"`` / ``"msaa"`` (several times slower on software GL).
        background: Sky colour.
    """

    def __init__(
        self,
        model,
        size: tuple[int, int] = (1280, 720),
        *,
        shadows: bool = True,
        segments: int = 14,
        anti_aliasing: str | None = None,
        background: str = "#dfe6ee",
    ):
        pv = _import_pyvista()
        self.model = model
        self.size = (int(size[0]), int(size[1]))
        n = model.character_count
        points, faces, vertex_body, cell_char = [], [], [], []
        offset = 0
        for c, layout in enumerate(model.layouts):
            for b, shape in enumerate(layout.shapes):
                p, t = shape_mesh(shape, segments)
                points.append(p)
                faces.append(t + offset)
                vertex_body.append(np.full(len(p), c * BODY_COUNT + b))
                cell_char.append(np.full(len(t), c))
                offset += len(p)
        self._local = np.concatenate(points).astype(np.float64) if n else np.zeros((0, 3))
        self._vertex_body = np.concatenate(vertex_body) if n else np.zeros(0, dtype=int)
        self._cell_char = np.concatenate(cell_char) if n else np.zeros(0, dtype=int)
        tris = np.concatenate(faces) if n else np.zeros((0, 3), dtype=np.int32)
        cells = np.hstack([np.full((len(tris), 1), 3), tris]).astype(np.int64).reshape(-1)

        theme = pv.themes.Theme()
        theme.multi_samples = 1
        pl = pv.Plotter(off_screen=True, window_size=list(self.size), theme=theme, lighting="light kit")
        pl.set_background(background)
        if anti_aliasing:
            pl.enable_anti_aliasing(anti_aliasing)
        self.plotter = pl

        self.mesh = pv.PolyData(self._local.copy(), cells)
        self.mesh.cell_data["phase"] = np.zeros(len(tris), dtype=np.float32)
        colors = [PHASE_COLORS[p] for p in RisePhase]
        self.characters_actor = pl.add_mesh(
            self.mesh,
            scalars="phase",
            cmap=colors,
            clim=(-0.5, len(colors) - 0.5),
            n_colors=len(colors),
            show_scalar_bar=False,
            interpolate_before_map=False,
            smooth_shading=False,
            specular=0.2,
            reset_camera=False,
        )
        self.shadow = pv.PolyData(self._local.copy(), cells) if shadows else None
        self.shadow_actor = None
        if shadows:
            self.shadow_actor = pl.add_mesh(
                self.shadow, color="#6b6f73", lighting=False, reset_camera=False, pickable=False
            )
        self._ground = pv.Plane(center=(0, 0, 0), direction=(0, 0, 1), i_size=10, j_size=10)
        self.ground_actor = pl.add_mesh(self._ground, color="#b9b4a8", ambient=0.25, reset_camera=False)
        self.legend_actor = pl.add_legend(
            labels=[[p.name.lower(), PHASE_COLORS[p]] for p in RisePhase if p != RisePhase.NONE],
            bcolor="white",
            border=True,
            size=(0.14, 0.3),
            loc="upper right",
            face="rectangle",
            background_opacity=0.8,
        )
        self._black_legend_text()
        self.text_actor = pl.add_text("", position=(12, self.size[1] - 12), font_size=12, color="black")
        self.text_actor.GetTextProperty().SetVerticalJustificationToTop()
        self._shown = False
        self._fitted = False

    def _black_legend_text(self):
        # vtkLegendBoxActor draws the label in the entry colour; yellow on white is unreadable. Unset the entry
        # colours (labels then use the text property) and colour the symbols with RGB cell scalars instead.
        from vtkmodules.util.numpy_support import numpy_to_vtk

        legend = self.legend_actor
        legend.GetEntryTextProperty().SetColor(0.1, 0.1, 0.1)
        legend.ScalarVisibilityOn()
        for i in range(legend.GetNumberOfEntries()):
            rgb = np.array(legend.GetEntryColor(i), dtype=np.float64)
            symbol = legend.GetEntrySymbol(i)
            if symbol is None:
                continue
            colors = np.tile(np.round(rgb * 255).astype(np.uint8), (symbol.GetNumberOfCells(), 1))
            arr = numpy_to_vtk(colors, deep=True)
            arr.SetName("rgb")
            symbol.GetCellData().SetScalars(arr)
            legend.SetEntryColor(i, -1.0, -1.0, -1.0)

    # ------------------------------------------------------------------ geometry
    def _world_points(self, body_q: np.ndarray) -> np.ndarray:
        q = np.asarray(body_q, dtype=np.float64).reshape(-1, 7)[self._vertex_body]
        rot = q[:, 3:7] / np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)
        return quat_rotate(rot, self._local) + q[:, 0:3]

    def fit_camera(self, body_q: np.ndarray, *, elevation_deg: float = 28.0, azimuth_deg: float = -60.0):
        """Sizes the ground and aims the camera at the crowd's bounds (called on the first frame).

        Args:
            body_q: Body poses [m, quat xyzw], shape (character_count, 14, 7).
            elevation_deg: Camera elevation above the ground plane [deg].
            azimuth_deg: Camera azimuth about +Z, from +X [deg].
        """
        pv = _import_pyvista()
        pos = np.asarray(body_q, dtype=np.float64).reshape(-1, 7)[:, 0:3]
        if len(pos) == 0:
            pos = np.zeros((1, 3))
        lo = pos.min(axis=0) - np.array([0.5, 0.5, 0.0])
        hi = np.maximum(pos.max(axis=0) + 0.5, lo + np.array([1.0, 1.0, 1.0]))
        hi[2] = max(hi[2], 1.9)
        lo[2] = 0.0
        center = 0.5 * (lo + hi)
        center[2] = 0.35 * hi[2]
        extent = float(np.linalg.norm(hi - lo))
        ground = pv.Plane(
            center=(center[0], center[1], 0.0),
            direction=(0, 0, 1),
            i_size=float(hi[0] - lo[0]) + 4.0 * max(2.0, 0.2 * extent),
            j_size=float(hi[1] - lo[1]) + 4.0 * max(2.0, 0.2 * extent),
        )
        self._ground.copy_from(ground)
        el, az = np.radians(elevation_deg), np.radians(azimuth_deg)
        direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        cam = self.plotter.camera
        cam.focal_point = tuple(center)
        cam.position = tuple(center + direction * extent * 2.0)
        cam.up = (0.0, 0.0, 1.0)
        cam.view_angle = 30.0
        self.plotter.renderer.ResetCamera(*np.stack([lo, hi], axis=1).reshape(-1))
        cam.zoom(1.35)
        self.plotter.renderer.ResetCameraClippingRange()
        self._fitted = True

    def render_frame(self, body_q: np.ndarray, phase: np.ndarray, time: float) -> np.ndarray:
        """Renders one frame.

        Args:
            body_q: Body poses [m, quat xyzw], shape (character_count, 14, 7).
            phase: :class:`~crowdrise.model.RisePhase` per character, shape (character_count,).
            time: Simulation time for the overlay [s].

        Returns:
            RGB image, uint8, shape (height, width, 3).
        """
        phase = np.asarray(phase).reshape(-1).astype(np.int64)
        if not self._fitted:
            self.fit_camera(body_q)
        if len(self._local):
            pts = self._world_points(body_q)
            self.mesh.points[:] = pts
            self.mesh.cell_data["phase"][:] = phase[self._cell_char]
            self.mesh.Modified()
            if self.shadow is not None:
                # Project along the light onto just above the ground.
                s = pts - (np.maximum(pts[:, 2:3], 0.0) / _LIGHT_DIR[2]) * _LIGHT_DIR
                s[:, 2] = 0.002
                self.shadow.points[:] = s
                self.shadow.Modified()
        counts = [f"{p.name.lower()} {int((phase == p).sum())}" for p in RisePhase if (phase == p).any()]
        self.text_actor.SetInput(f"t = {time:6.2f} s   {len(phase)} characters\n" + "   ".join(counts))
        if not self._shown:
            self.plotter.show(auto_close=False, interactive=False)
            self._shown = True
        else:
            self.plotter.render()
        return np.asarray(self.plotter.screenshot(return_img=True))[..., :3].copy()

    def close(self):
        """Releases the render window."""
        self.plotter.close()


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.tmp{path.suffix}")


class PreviewWriter:
    """Sink rendering recorded chunks to PNG key frames, an MP4 and a GIF (each written atomically).

    Args:
        model: The :class:`~crowdrise.model.CrowdModel`.
        out_dir: Output directory (created if missing).
        renderer: A :class:`PreviewRenderer` (default: one at ``size``).
        size: Image size when creating the renderer.
        fps: Frames per second of the recording (default: the model's).
        video_fps: MP4 frame rate (frames are subsampled to it); ``None`` disables the MP4.
        gif_fps: GIF frame rate; ``None`` disables the GIF.
        gif_width: GIF width [pixels] (height keeps the aspect ratio).
        png_every: Write a PNG key frame every this many seconds of simulation (``None``: none).
        png_times: Simulation times [s] at which to write PNG key frames (the first frame at or after each).
        name: Base name of the outputs: ``<name>.mp4``, ``<name>.gif``, ``<name>_<frame>.png``.
    """

    def __init__(
        self,
        model,
        out_dir: str | os.PathLike,
        *,
        renderer: PreviewRenderer | None = None,
        size: tuple[int, int] = (1280, 720),
        fps: float | None = None,
        video_fps: float | None = 30.0,
        gif_fps: float | None = 10.0,
        gif_width: int = 480,
        png_every: float | None = 1.0,
        png_times: Iterable[float] = (),
        name: str = "preview",
    ):
        self.model = model
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.renderer = renderer or PreviewRenderer(model, size)
        self.fps = float(fps if fps is not None else model.physics_config.fps)
        self.name = name
        self._video_stride = None if video_fps is None else max(1, round(self.fps / video_fps))
        self._gif_stride = None if gif_fps is None else max(1, round(self.fps / gif_fps))
        self.gif_width = int(gif_width)
        self._png_stride = None if png_every is None else max(1, round(png_every * self.fps))
        self._png_frames = sorted({int(np.ceil(t * self.fps - 1e-6)) for t in png_times})
        self._video = None
        self._video_tmp: Path | None = None
        self._gif_frames: list = []
        self.pngs: list[Path] = []
        """Key frames written so far."""
        self.frames_rendered = 0
        self._closed = False

    def _wanted(self, f: int) -> tuple[bool, bool, bool]:
        video = self._video_stride is not None and f % self._video_stride == 0
        gif = self._gif_stride is not None and f % self._gif_stride == 0
        png = (self._png_stride is not None and f % self._png_stride == 0) or bool(
            self._png_frames and f >= self._png_frames[0]
        )
        return video, gif, png

    def write_chunk(self, frames: np.ndarray, body_q: np.ndarray, phase: np.ndarray):
        """Renders the frames of a chunk that any output needs (a :class:`~crowdrise.recorder.FrameRecorder` sink)."""
        if self._closed:
            raise RuntimeError("PreviewWriter is already finished")
        for k, f in enumerate(np.asarray(frames, dtype=np.int64)):
            video, gif, png = self._wanted(int(f))
            if not (video or gif or png):
                continue
            img = self.renderer.render_frame(body_q[k], phase[k], f / self.fps)
            self.frames_rendered += 1
            if video:
                self._append_video(img)
            if gif:
                self._append_gif(img)
            if png:
                while self._png_frames and f >= self._png_frames[0]:
                    self._png_frames.pop(0)
                self._write_png(img, int(f))

    def _append_video(self, img: np.ndarray):
        if self._video is None:
            import imageio

            self._video_tmp = _tmp_name(self.out_dir / f"{self.name}.mp4")
            self._video = imageio.get_writer(
                self._video_tmp,
                format="FFMPEG",
                mode="I",
                fps=self.fps / self._video_stride,
                codec="libx264",
                quality=7,
                pixelformat="yuv420p",
                macro_block_size=2,
            )
        self._video.append_data(img)

    def _append_gif(self, img: np.ndarray):
        from PIL import Image

        h, w = img.shape[:2]
        small = Image.fromarray(img).resize((self.gif_width, max(2, round(h * self.gif_width / w))), Image.BILINEAR)
        self._gif_frames.append(small.quantize(colors=96, method=Image.Quantize.MEDIANCUT))

    def _write_png(self, img: np.ndarray, frame: int):
        from PIL import Image

        path = self.out_dir / f"{self.name}_{frame:06d}.png"
        tmp = _tmp_name(path)
        Image.fromarray(img).save(tmp)
        os.replace(tmp, path)
        self.pngs.append(path)

    def finish(self) -> dict[str, Path]:
        """Closes the MP4 and writes the GIF; returns the written outputs by kind (``mp4``, ``gif``)."""
        out = {}
        self._closed = True
        if self._video is not None:
            self._video.close()
            self._video = None
            out["mp4"] = self.out_dir / f"{self.name}.mp4"
            os.replace(self._video_tmp, out["mp4"])
        if self._gif_frames:
            out["gif"] = self.out_dir / f"{self.name}.gif"
            tmp = _tmp_name(out["gif"])
            duration_ms = 1000.0 * self._gif_stride / self.fps
            first, *rest = self._gif_frames
            first.save(tmp, save_all=True, append_images=rest, duration=duration_ms, loop=0, optimize=False)
            os.replace(tmp, out["gif"])
            self._gif_frames = []
        return out

    def abort(self):
        """Stops without producing the MP4 / GIF (key frames already written stay)."""
        self._closed = True
        if self._video is not None:
            self._video.close()
            self._video = None
            Path(self._video_tmp).unlink(missing_ok=True)
        self._gif_frames = []
