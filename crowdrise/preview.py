"""Off-screen preview of a recorded crowd: PNG key frames, an MP4 and a GIF, from one render per sampled frame.

Each image is the 3D view of the crowd with a side panel to its right (the panel never covers the scene): the
time, every phase by the name a viewer knows (:func:`crowdrise.model.phase_label`: the paper's phases 0, 1, 2 and
their sub-stages) with its colour and head count, how many are on their feet, down, and back up after being
down, and a strip chart of the crowd's phases over time so far, so the recovery reads at a glance.

:class:`PreviewWriter` keeps the sampled frames' poses (a few MB for a CPU-sized crowd) and renders them when the
recording ends, so the camera is fit once to every character at every sampled frame: nobody leaves the picture
and the view does not move. The MP4 and the GIF play at the rate the frames were sampled at (real speed).

All characters' shapes are one merged triangle mesh whose points are updated in place each frame and whose
cells are coloured by the character's phase (one colour per paper-level group, a shade per sub-phase, grey for a
value without a colour), plus a ground plane and cheap projected shadows.

``pyvista`` / ``imageio`` / ``PIL`` are imported lazily. Headless rendering uses EGL (Debian packages
``libegl1 libegl-mesa0 libgl1-mesa-dri``); ``VTK_DEFAULT_OPENGL_WINDOW`` is defaulted to ``vtkEGLRenderWindow``
before VTK loads.
"""

from __future__ import annotations

import math
import os
import time as _time
import uuid
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from .export_usd import quat_rotate, shape_mesh
from .humanoid import BODY_NAMES
from .model import RisePhase, phase_group, phase_label

__all__ = ["PHASE_COLORS", "UNKNOWN_COLOR", "PreviewRenderer", "PreviewWriter", "legend_entries", "phase_color"]

BODY_COUNT = len(BODY_NAMES)

UNKNOWN_COLOR = "#9e9e9e"
"""Colour of a phase value no group colour covers."""

_GROUP_COLORS = {
    "STANDING": "#43a047",
    "FALLING": "#e53935",
    "SETTLING": "#fb8c00",
    "RESTING": "#8e24aa",
    "ROLLING": "#1e88e5",  # the paper's phase 0 (roll, push-up, tuck)
    "CRAWLING": "#00acc1",  # phase 1
    "LIFTING": "#fdd835",  # phase 2
    "QUARANTINED": "#212121",
}
"""Base colour of each phase group (by the group's :class:`~crowdrise.model.RisePhase` name)."""
_PAPER_COLORS = {"phase 0": _GROUP_COLORS["ROLLING"], "phase 1": _GROUP_COLORS["CRAWLING"], "phase 2": "#fdd835"}
"""Fallback by label prefix, for a rise sub-phase whose group has no colour of its own."""
_GROUP_ORDER = ("STANDING", "FALLING", "SETTLING", "RESTING", "ROLLING", "CRAWLING", "LIFTING", "QUARANTINED")
"""Legend order of the groups: on their feet, the fall, the rise in the paper's order, the broken."""

_LIGHT_DIR = np.array([0.35, 0.25, -1.0]) / np.linalg.norm([0.35, 0.25, -1.0])
"""Direction the shadow-casting light travels (down, slightly toward +X/+Y)."""

_GROUND = "#b9b4a8"
_SHADOW = "#6b6f73"
_SKY = "#dfe6ee"
_PANEL_BG = "#f7f7f5"
_TEXT = "#1e1e1e"
_TEXT_DIM = "#6d6d6d"


def _group_name(phase: int) -> str | None:
    g = phase_group(phase)
    return RisePhase(g).name if g in RisePhase._value2member_map_ else None


def _hex_rgb(color: str) -> np.ndarray:
    c = color.lstrip("#")
    return np.array([int(c[i : i + 2], 16) for i in (0, 2, 4)], dtype=np.float64)


def _rgb_hex(rgb) -> str:
    return "#" + "".join(f"{int(round(min(255.0, max(0.0, v)))):02x}" for v in rgb)


def phase_color(phase: int) -> str:
    """Display colour (hex RGB) of a phase: its group's colour, lighter for each further sub-phase of the group,
    :data:`UNKNOWN_COLOR` for a value no group covers."""
    phase = int(phase)
    if phase not in RisePhase._value2member_map_ or phase == RisePhase.NONE:
        return UNKNOWN_COLOR
    group = phase_group(phase)
    base = _GROUP_COLORS.get(_group_name(phase) or "")
    if base is None:
        base = next((c for k, c in _PAPER_COLORS.items() if phase_label(phase).startswith(k)), UNKNOWN_COLOR)
    # the group's own value keeps the base colour; its other members get lighter in value order
    others = [int(p) for p in RisePhase if phase_group(p) == group and int(p) != group]
    if phase not in others:
        return base
    step = (others.index(phase) + 1) / (len(others) + 0.5)
    rgb = _hex_rgb(base)
    return _rgb_hex(rgb + 0.6 * step * (255.0 - rgb))


PHASE_COLORS: dict[RisePhase, str] = {p: phase_color(p) for p in RisePhase}
"""Colour of each rise phase (hex RGB), from :func:`phase_color`."""


def legend_entries() -> list[tuple[str, str, tuple[int, ...]]]:
    """``(label, colour, phase values)`` per legend row: every :class:`~crowdrise.model.RisePhase` but NONE, by its
    :func:`~crowdrise.model.phase_label`, phases sharing a label on one row; ordered by group (on their feet, the
    fall, the paper's rise phases 0, 1, 2, quarantined, then any other), then by value."""

    def key(p):
        name = _group_name(p)
        return (_GROUP_ORDER.index(name) if name in _GROUP_ORDER else len(_GROUP_ORDER), phase_group(p), int(p))

    rows: dict[str, list[int]] = {}
    for p in sorted((p for p in RisePhase if p != RisePhase.NONE), key=key):
        rows.setdefault(phase_label(p), []).append(int(p))
    return [(label, phase_color(values[0]), tuple(values)) for label, values in rows.items()]


def _on_feet_values() -> np.ndarray:
    return np.array([int(p) for p in RisePhase if _group_name(p) == "STANDING"], dtype=np.int64)


_MIN_PANEL_WIDTH = 200
"""Narrowest side panel [pixels] in a shrunk frame (its labels stay readable)."""


def _shrink(img: np.ndarray, k: int) -> np.ndarray:
    """Box-averages an RGB image down by the whole factor ``k`` (rows and columns past a multiple of ``k`` are
    dropped, and the height is kept even)."""
    from PIL import Image

    h, w = img.shape[0] // k, img.shape[1] // k
    h, w = max(2, h // 2 * 2), max(2, w)
    return np.asarray(Image.fromarray(np.ascontiguousarray(img[: h * k, : w * k])).reduce(k))


def _import_pyvista():
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    return pv


# ---------------------------------------------------------------------------------------------- side panel
class _Panel:
    """The side panel (PIL): title, time, legend rows with counts, tallies and the phase strip chart."""

    def __init__(self, size: tuple[int, int], entries, title: str, subtitle: str):
        from PIL import Image, ImageDraw, ImageFont

        self.w, self.h = int(size[0]), int(size[1])
        s = self.h / 720.0
        self.fonts = {
            "title": ImageFont.load_default(size=max(13, round(26 * s))),
            "text": ImageFont.load_default(size=max(10, round(17 * s))),
            "small": ImageFont.load_default(size=max(9, round(14 * s))),
        }
        self.pad = max(6, round(16 * s))
        self.entries = entries
        self.colors = np.array([_hex_rgb(c) for _, c, _ in entries], dtype=np.uint8)
        pad, w = self.pad, self.w
        base = Image.new("RGB", (self.w, self.h), _PANEL_BG)
        d = ImageDraw.Draw(base)
        d.line([(0, 0), (0, self.h)], fill="#c9c9c4", width=max(1, round(2 * s)))
        y = pad
        d.text((pad, y), title, font=self.fonts["title"], fill=_TEXT)
        y += round(self.fonts["title"].size * 1.25)
        if subtitle:
            d.text((pad, y), subtitle, font=self.fonts["small"], fill=_TEXT_DIM)
            y += round(self.fonts["small"].size * 1.4)
        self.time_y = y + round(4 * s)
        y = self.time_y + round(self.fonts["text"].size * 1.35)
        self.bar = (pad, y, w - pad, y + max(3, round(6 * s)))
        d.rectangle(self.bar, fill="#dcdcd6")
        y = self.bar[3] + round(14 * s)
        # the chart takes the bottom; legend rows and tallies share what is left
        chart_h = max(30, round(130 * s))
        self.chart = (pad, self.h - pad - chart_h, w - pad, self.h - pad)
        chart_label_y = self.chart[1] - round(self.fonts["small"].size * 1.5)
        rows = len(entries) + 4  # legend rows, a gap and three tallies
        self.row_h = max(1, min(round(25 * s), (chart_label_y - y - round(6 * s)) // rows))
        sw = max(6, min(round(15 * s), self.row_h - 2))
        self.rows_y = y
        self.count_x = w - pad
        for i, (label, color, _) in enumerate(entries):
            ry = y + i * self.row_h
            d.rectangle((pad, ry + (self.row_h - sw) // 2, pad + sw, ry + (self.row_h - sw) // 2 + sw), fill=color)
            d.text(
                (pad + sw + round(8 * s), ry + self.row_h // 2), label, font=self.fonts["text"], fill=_TEXT, anchor="lm"
            )
        self.tally_y = y + (len(entries) + 1) * self.row_h
        d.line([(pad, self.tally_y - self.row_h // 2), (w - pad, self.tally_y - self.row_h // 2)], fill="#d5d5cf")
        self.tally_labels = ("on their feet", "down", "back up after being down")
        for i, label in enumerate(self.tally_labels):
            d.text(
                (pad, self.tally_y + i * self.row_h + self.row_h // 2),
                label,
                font=self.fonts["text"],
                fill=_TEXT,
                anchor="lm",
            )
        d.text((pad, chart_label_y), "phases over time", font=self.fonts["small"], fill=_TEXT_DIM)
        x0, y0, x1, y1 = self.chart
        d.rectangle((x0 - 1, y0 - 1, x1, y1), outline="#c9c9c4", fill="#ececE8")
        self.base = base
        self._draw = ImageDraw

    def draw(
        self,
        t: float,
        duration: float,
        counts: np.ndarray,
        tallies: tuple[int, int, int],
        total: int,
        history: tuple[np.ndarray, np.ndarray],
    ) -> np.ndarray:
        """The panel at time ``t``; ``history`` = (times (k,), counts (k, entries)) of the frames so far."""
        from PIL import Image

        img = self.base.copy()
        d = self._draw.Draw(img)
        f, pad = self.fonts, self.pad
        d.text((pad, self.time_y), f"t = {t:5.1f} s", font=f["text"], fill=_TEXT)
        if duration > 0:
            d.text((self.w - pad, self.time_y), f"of {duration:.1f} s", font=f["small"], fill=_TEXT_DIM, anchor="ra")
            x0, y0, x1, y1 = self.bar
            d.rectangle((x0, y0, x0 + round((x1 - x0) * min(1.0, max(0.0, t / duration))), y1), fill="#5b6b7b")
        for i, c in enumerate(counts):
            ry = self.rows_y + i * self.row_h + self.row_h // 2
            d.text((self.count_x, ry), f"{int(c)}", font=f["text"], fill=_TEXT if c else "#b0b0aa", anchor="rm")
        for i, v in enumerate(tallies):
            ry = self.tally_y + i * self.row_h + self.row_h // 2
            d.text((self.count_x, ry), f"{v} / {total}" if i == 0 else f"{v}", font=f["text"], fill=_TEXT, anchor="rm")
        chart = self._chart(t, duration, total, *history)
        if chart is not None:
            img.paste(Image.fromarray(chart), (self.chart[0], self.chart[1]))
        return np.asarray(img)

    def _chart(self, t: float, duration: float, total: int, times: np.ndarray, counts: np.ndarray):
        """Stacked head count per legend row over time (0 .. duration along x), drawn up to ``t``."""
        x0, y0, x1, y1 = self.chart
        cw, ch = x1 - x0, y1 - y0
        if len(times) == 0 or total <= 0 or cw <= 0 or ch <= 0:
            return None
        span = duration if duration > 0 else max(float(times[-1]), 1e-6)
        col_t = (np.arange(cw) + 0.5) * span / cw
        shown = col_t <= t + 0.5 * span / cw
        idx = np.clip(np.searchsorted(times, col_t, side="right") - 1, 0, len(times) - 1)
        cum = np.cumsum(counts[idx], axis=1) / float(total)  # (cw, entries)
        level = (ch - np.arange(ch) - 0.5) / ch  # top row is the highest level
        which = (cum[None, :, :] < level[:, None, None]).sum(axis=2)  # (ch, cw): stacked entry index
        palette = np.vstack([self.colors, _hex_rgb("#ececE8").astype(np.uint8)])
        which = np.where(shown[None, :], np.minimum(which, len(self.colors)), len(self.colors))
        return palette[which]


# ---------------------------------------------------------------------------------------------- renderer
class PreviewRenderer:
    """Renders crowd frames off screen into RGB images: the 3D view with the side panel to its right.

    Args:
        model: The :class:`~crowdrise.model.CrowdModel` (its ``layouts`` give the shapes).
        size: Image (width, height) [pixels], panel included (both rounded down to even numbers for video).
        panel: Draw the side panel (legend, counts, chart); without it the 3D view takes the whole image.
        panel_fraction: Share of the width the panel takes.
        title: Panel title (e.g. the scene name); ``subtitle`` goes under it.
        duration: Length of the run [s], for the panel's progress bar and chart (default: the time of the
            latest frame rendered).
        shadows: Draw shapes flattened onto the ground along the light direction, in dark grey.
        segments: Tessellation of capsules and spheres.
        anti_aliasing: ``None`` (fastest), ``"fxaa"`` (cheap on GPUs; VTK's EGL/OSMesa builds fall back to SSAA),
            ``"ssaa"`` / ``"msaa"`` (several times slower on software GL).
        elevation_deg: Camera elevation above the ground plane [deg].
        azimuth_deg: Camera azimuth about +Z, from +X [deg].
    """

    def __init__(
        self,
        model,
        size: tuple[int, int] = (1280, 720),
        *,
        panel: bool = True,
        panel_fraction: float = 0.25,
        title: str = "",
        subtitle: str = "",
        duration: float | None = None,
        shadows: bool = True,
        segments: int = 10,
        anti_aliasing: str | None = None,
        background: str = _SKY,
        elevation_deg: float = 40.0,
        azimuth_deg: float = -60.0,
    ):
        pv = _import_pyvista()
        self.model = model
        w, h = max(2, int(size[0]) // 2 * 2), max(2, int(size[1]) // 2 * 2)
        self.size = (w, h)
        self.panel_width = max(2, round(w * panel_fraction) // 2 * 2) if panel else 0
        self.scene_size = (w - self.panel_width, h)
        """Size of the 3D view (the left part of the image) [pixels]."""
        self.title = title
        self.subtitle = subtitle
        self.duration = duration
        self.elevation_deg = float(elevation_deg)
        self.azimuth_deg = float(azimuth_deg)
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
        # each body's bounding sphere in its own frame (centre, radius): what the camera must keep in view
        bodies = n * BODY_COUNT
        cnt = np.maximum(np.bincount(self._vertex_body, minlength=bodies), 1)[:, None]
        centre = np.stack([np.bincount(self._vertex_body, self._local[:, i], bodies) for i in range(3)], 1) / cnt
        self._sphere_centre = centre
        dist = np.linalg.norm(self._local - centre[self._vertex_body], axis=1)
        self._sphere_radius = np.zeros(bodies)
        np.maximum.at(self._sphere_radius, self._vertex_body, dist)

        # phase value -> RGB, the last row for values without a colour
        values = [int(p) for p in RisePhase]
        self._lut = np.tile(_hex_rgb(UNKNOWN_COLOR).astype(np.uint8), (max(values) + 2, 1))
        for v in values:
            self._lut[v] = _hex_rgb(phase_color(v))
        self.entries = legend_entries()
        self._entry_of = np.full(len(self._lut), -1, dtype=np.int64)  # phase value -> legend row
        for i, (_, _, vals) in enumerate(self.entries):
            self._entry_of[list(vals)] = i
        self._on_feet = _on_feet_values()

        theme = pv.themes.Theme()
        theme.multi_samples = 1
        # One directional light from the camera's upper left: VTK's five-light kit costs twice the frame time on
        # software GL for little visible gain at crowd scale.
        pl = pv.Plotter(off_screen=True, window_size=list(self.scene_size), theme=theme, lighting="none")
        light = pv.Light(light_type="camera light", position=(-1.0, 1.0, 1.0), focal_point=(0, 0, 0), intensity=1.0)
        light.positional = False
        pl.add_light(light)
        pl.set_background(background)
        if anti_aliasing:
            pl.enable_anti_aliasing(anti_aliasing)
        self.plotter = pl

        self.mesh = pv.PolyData(self._local.copy(), cells)
        self.mesh.cell_data["rgb"] = np.zeros((len(tris), 3), dtype=np.uint8)
        self.characters_actor = pl.add_mesh(
            self.mesh,
            scalars="rgb",
            rgb=True,
            show_scalar_bar=False,
            smooth_shading=False,
            ambient=0.35,
            diffuse=0.75,
            specular=0.15,
            reset_camera=False,
        )
        self.shadow = pv.PolyData(self._local.copy(), cells) if shadows else None
        self.shadow_actor = None
        if shadows:
            self.shadow_actor = pl.add_mesh(
                self.shadow, color=_SHADOW, lighting=False, reset_camera=False, pickable=False
            )
        self._ground = pv.Plane(center=(0, 0, 0), direction=(0, 0, 1), i_size=10, j_size=10)
        self.ground_actor = pl.add_mesh(self._ground, color=_GROUND, lighting=False, reset_camera=False)
        self._panels: dict[tuple[int, int], _Panel] = {}
        self._ever_down = np.zeros(n, dtype=bool)
        self._hist_t: list[float] = []
        self._hist_counts: list[np.ndarray] = []
        self._shown = False
        self._fitted = False

    # ------------------------------------------------------------------ geometry
    def _world_points(self, body_q: np.ndarray) -> np.ndarray:
        q = np.asarray(body_q, dtype=np.float64).reshape(-1, 7)[self._vertex_body]
        rot = q[:, 3:7] / np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)
        return quat_rotate(rot, self._local) + q[:, 0:3]

    def body_spheres(self, body_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World bounding spheres of every body: centres (..., character_count * 14, 3) [m] and radii (bodies,)."""
        q = np.asarray(body_q, dtype=np.float64).reshape(*np.shape(body_q)[:-3], -1, 7)
        rot = q[..., 3:7] / np.maximum(np.linalg.norm(q[..., 3:7], axis=-1, keepdims=True), 1e-12)
        centres = quat_rotate(rot, np.broadcast_to(self._sphere_centre, (*rot.shape[:-1], 3))) + q[..., 0:3]
        return centres, self._sphere_radius

    def _camera_basis(self):
        el, az = math.radians(self.elevation_deg), math.radians(self.azimuth_deg)
        back = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        fwd = -back
        right = np.cross(fwd, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        return back, fwd, right, up

    def fit_camera(self, body_q: np.ndarray, phase: np.ndarray | None = None, *, margin: float = 0.04):
        """Aims the camera so every body of every given frame is in view, and sizes the ground around them.

        Args:
            body_q: Body poses [m, quat xyzw] of one frame, shape (character_count, 14, 7), or of several,
                shape (frames, character_count, 14, 7).
            phase: :class:`~crowdrise.model.RisePhase` per character, shape (character_count,) or (frames,
                character_count): quarantined characters (parked far away by the simulator) are left out.
            margin: Free border on each side, as a share of the view's half width / height.
        """
        pv = _import_pyvista()
        q = np.asarray(body_q, dtype=np.float64)
        q = q.reshape(-1, *q.shape[-3:]) if q.ndim == 4 else q.reshape(1, *q.shape[-3:])
        centres, radius = self.body_spheres(q)  # (frames, bodies, 3)
        keep = np.isfinite(centres).all(axis=-1)
        if phase is not None:
            ph = np.broadcast_to(
                np.asarray(phase).reshape(-1, self.model.character_count), (len(q), keep.shape[1] // BODY_COUNT)
            )
            keep &= np.repeat(ph != int(RisePhase.QUARANTINED), BODY_COUNT, axis=1)
        rad = np.broadcast_to(radius, keep.shape)[keep]
        pts = centres[keep]
        if len(pts) == 0:
            pts, rad = np.array([[0.0, 0.0, 0.9]]), np.array([0.9])
        lo, hi = (pts - rad[:, None]).min(axis=0), (pts + rad[:, None]).max(axis=0)
        lo[2] = min(lo[2], 0.0)
        back, fwd, right, up = self._camera_basis()
        w, h = self.scene_size
        tan_v = math.tan(math.radians(30.0) / 2.0) * (1.0 - margin)
        tan_h = tan_v * w / h
        focal = 0.5 * (lo + hi)
        dist = 1.0
        for _ in range(4):  # centre the projected crowd, then back off until every sphere fits
            rel = pts - focal
            x, y, z = rel @ right, rel @ up, rel @ fwd
            dist = max(
                float(np.max((np.abs(x) + rad) / tan_h - z)),
                float(np.max((np.abs(y) + rad) / tan_v - z)),
                float(np.max(rad - z)) + 0.5,
            )
            depth = dist + z
            px, py = x / (depth * tan_h), y / (depth * tan_v)
            focal = focal + right * 0.5 * (px.max() + px.min()) * dist * tan_h
            focal = focal + up * 0.5 * (py.max() + py.min()) * dist * tan_v
        rel = pts - focal
        x, y, z = rel @ right, rel @ up, rel @ fwd
        dist = max(
            float(np.max((np.abs(x) + rad) / tan_h - z)),
            float(np.max((np.abs(y) + rad) / tan_v - z)),
            float(np.max(rad - z)) + 0.5,
        )
        cam = self.plotter.camera
        cam.focal_point = tuple(focal)
        cam.position = tuple(focal + back * dist)
        cam.up = (0.0, 0.0, 1.0)
        cam.view_angle = 30.0
        extent = float(np.max(hi[:2] - lo[:2]))
        span = 4.0 * extent + 40.0  # far beyond the view's lower corners; the far edge meets the sky
        ground = pv.Plane(
            center=(0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0),
            direction=(0, 0, 1),
            i_size=span,
            j_size=span,
        )
        self._ground.copy_from(ground)
        self.plotter.renderer.ResetCameraClippingRange()
        self._fitted = True

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (x right, y down) in the image of world points [m], shape (..., 3) -> (..., 2);
        ``inf`` for points behind the camera."""
        p = np.asarray(points, dtype=np.float64)
        cam = self.plotter.camera
        w, h = self.scene_size
        m = cam.GetCompositeProjectionTransformMatrix(w / h, -1.0, 1.0)
        mat = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])
        hom = np.concatenate([p, np.ones((*p.shape[:-1], 1))], axis=-1) @ mat.T
        wc = hom[..., 3:4]
        with np.errstate(divide="ignore", invalid="ignore"):
            ndc = np.where(wc > 0, hom[..., 0:2] / wc, np.inf)
        return np.stack([(ndc[..., 0] + 1.0) * 0.5 * w, (1.0 - ndc[..., 1]) * 0.5 * h], axis=-1)

    # ------------------------------------------------------------------ images
    def render_scene(self, body_q: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """The 3D view alone, RGB uint8, shape (height, scene width, 3); fits the camera on first use."""
        phase = np.asarray(phase).reshape(-1).astype(np.int64)
        if not self._fitted:
            self.fit_camera(body_q, phase)
        if len(self._local):
            pts = self._world_points(body_q)
            self.mesh.points[:] = pts
            self.mesh.cell_data["rgb"][:] = self._lut[np.clip(phase, 0, len(self._lut) - 1)][self._cell_char]
            self.mesh.Modified()
            if self.shadow is not None:
                # Project along the light onto just above the ground.
                s = pts - (np.maximum(pts[:, 2:3], 0.0) / _LIGHT_DIR[2]) * _LIGHT_DIR
                s[:, 2] = 0.002
                self.shadow.points[:] = s
                self.shadow.Modified()
        if not self._shown:
            self.plotter.show(auto_close=False, interactive=False)
            self._shown = True
        else:
            self.plotter.render()
        return np.asarray(self.plotter.screenshot(return_img=True))[..., :3]

    def panel_state(self, phase: np.ndarray, time: float) -> dict:
        """Advances the panel's bookkeeping (who has been down, the chart's history) to a frame; call in time
        order. Returns what :meth:`compose` draws."""
        phase = np.asarray(phase).reshape(-1).astype(np.int64)
        on_feet = np.isin(phase, self._on_feet)
        self._ever_down |= ~on_feet & (phase != int(RisePhase.NONE))
        rows = self._entry_of[np.clip(phase, 0, len(self._entry_of) - 1)]
        counts = np.bincount(rows[rows >= 0], minlength=len(self.entries))
        if not self._hist_t or time > self._hist_t[-1]:
            self._hist_t.append(float(time))
            self._hist_counts.append(counts)
        tallies = (int(on_feet.sum()), int((~on_feet).sum()), int((on_feet & self._ever_down).sum()))
        return {"time": float(time), "counts": counts, "tallies": tallies}

    def compose(self, scene: np.ndarray, state: dict, scale: int = 1) -> np.ndarray:
        """The image: ``scene`` (from :meth:`render_scene`) with the panel to its right.

        Args:
            scene: The 3D view, shape (height, scene width, 3).
            state: From :meth:`panel_state`.
            scale: Whole factor to shrink by (the GIF's smaller frames): the 3D view is box-averaged, the panel is
                drawn at the smaller size, no narrower than :data:`_MIN_PANEL_WIDTH` so its text stays legible.
        """
        k = max(1, int(scale))
        small = scene if k == 1 else _shrink(scene, k)
        if not self.panel_width:
            return small.copy() if k == 1 else small
        h, sw = small.shape[:2]
        pw = self.panel_width if k == 1 else max(self.panel_width // k, min(self.panel_width, _MIN_PANEL_WIDTH))
        panel = self._panels.get((pw, h))
        if panel is None:
            panel = self._panels[(pw, h)] = _Panel((pw, h), self.entries, self.title, self.subtitle)
        duration = self.duration if self.duration else (self._hist_t[-1] if self._hist_t else 0.0)
        hist = (np.asarray(self._hist_t), np.asarray(self._hist_counts).reshape(-1, len(self.entries)))
        side = panel.draw(state["time"], duration, state["counts"], state["tallies"], self.model.character_count, hist)
        out = np.empty((h, sw + pw, 3), dtype=np.uint8)
        out[:, :sw] = small
        out[:, sw:] = side
        return out

    def render_frame(self, body_q: np.ndarray, phase: np.ndarray, time: float) -> np.ndarray:
        """Renders one frame (call in time order: the panel counts who has been down so far).

        Args:
            body_q: Body poses [m, quat xyzw], shape (character_count, 14, 7).
            phase: :class:`~crowdrise.model.RisePhase` per character, shape (character_count,).
            time: Simulation time for the panel [s].

        Returns:
            RGB image, uint8, shape (height, width, 3).
        """
        scene = self.render_scene(body_q, phase)
        return self.compose(scene, self.panel_state(phase, time))

    def gif_palette(self, sample: np.ndarray | None = None):
        """A fixed 256-colour palette (PIL "P" image) for GIF frames: the panel's greys, shading ramps of every
        phase colour, and the colours of ``sample`` (a first frame: lit ground, sky, shadows). One palette for all
        frames: no flicker between frames, and mapping a frame to it is fast."""
        from PIL import Image

        colors = [_hex_rgb(c) for c in (_SKY, _PANEL_BG, "#c9c9c4", "#dcdcd6", "#5b6b7b", "#ececE8", _TEXT_DIM)]
        colors += [np.full(3, v) for v in np.linspace(20.0, 250.0, 16)]
        bases = [c for _, c, _ in self.entries] + [UNKNOWN_COLOR, _SHADOW]
        levels = max(3, min(8, (176 - len(colors)) // len(bases)))
        for b in bases:
            rgb = _hex_rgb(b)
            colors += [np.clip(rgb * g + max(0.0, g - 1.0) * 120.0, 0.0, 255.0) for g in np.linspace(0.35, 1.2, levels)]
        room = 256 - len(colors)
        if sample is not None and room > 0:
            q = Image.fromarray(np.ascontiguousarray(sample)).quantize(colors=room, method=Image.Quantize.MEDIANCUT)
            used = len(q.getcolors(256) or ())
            colors += list(np.array(q.getpalette()[: 3 * used], dtype=np.float64).reshape(-1, 3))
        flat = np.clip(np.round(np.array(colors[:256])), 0, 255).astype(np.uint8).reshape(-1)
        pal = Image.new("P", (1, 1))
        pal.putpalette(flat.tolist() + [0] * (768 - len(flat)))
        return pal

    def close(self):
        """Releases the render window."""
        self.plotter.close()


# ---------------------------------------------------------------------------------------------- writer
def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.tmp{path.suffix}")


class PreviewWriter:
    """Sink that keeps sampled frames and renders them, when the recording ends, to PNG key frames, an MP4 and a
    GIF (each written atomically). Each sampled frame is rendered once for all three.

    Keeping the frames lets the camera frame every character over the whole run; past ``max_buffer_bytes`` of
    poses the frames kept so far are rendered with the camera fit to them (plus a margin) and later ones as they
    come.

    Args:
        model: The :class:`~crowdrise.model.CrowdModel`.
        out_dir: Output directory (created if missing).
        renderer: A :class:`PreviewRenderer` (default: one at ``size``, closed by :meth:`finish`).
        size: Image size when creating the renderer.
        fps: Frames per second of the recording (default: the model's).
        video_fps: Rate frames are sampled at for the MP4 (rounded to a whole recording-frame stride; the file
            plays at that sampled rate, real speed); ``None`` disables the MP4.
        gif_fps: The same for the GIF (GIF frame times are whole hundredths of a second); ``None``: no GIF.
        gif_scale: GIF frames are the image shrunk by this whole factor (the panel drawn at the smaller size).
        png_every: Write a PNG key frame every this many seconds of simulation (``None``: none).
        png_times: Simulation times [s] at which to write PNG key frames (the first frame at or after each).
        name: Base name of the outputs: ``<name>.mp4``, ``<name>.gif``, ``<name>_<frame>.png``.
        max_buffer_bytes: Poses kept before rendering starts.
    """

    def __init__(
        self,
        model,
        out_dir: str | os.PathLike,
        *,
        renderer: PreviewRenderer | None = None,
        size: tuple[int, int] = (1280, 720),
        fps: float | None = None,
        video_fps: float | None = 10.0,
        gif_fps: float | None = 10.0,
        gif_scale: int = 2,
        png_every: float | None = 1.0,
        png_times: Iterable[float] = (),
        name: str = "preview",
        max_buffer_bytes: int = 1 << 30,
    ):
        self.model = model
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._owns_renderer = renderer is None
        self.renderer = renderer or PreviewRenderer(model, size)
        self.fps = float(fps if fps is not None else model.physics_config.fps)
        self.name = name
        self._video_stride = None if video_fps is None else max(1, round(self.fps / video_fps))
        self._gif_stride = None if gif_fps is None else max(1, round(self.fps / gif_fps))
        self.gif_scale = max(1, int(gif_scale))
        self._png_stride = None if png_every is None else max(1, round(png_every * self.fps))
        self._png_frames = sorted({int(np.ceil(t * self.fps - 1e-6)) for t in png_times})
        self.max_buffer_bytes = int(max_buffer_bytes)
        self._kept: list[tuple[int, np.ndarray, np.ndarray, tuple[bool, bool, bool]]] = []
        self._kept_bytes = 0
        self._streaming = False
        self._video = None
        self._video_tmp: Path | None = None
        self._gif_frames: list = []
        self._gif_palette = None
        self.pngs: list[Path] = []
        """Key frames written so far."""
        self.frames_rendered = 0
        self.timings: dict[str, float] = {"fit": 0.0, "render": 0.0, "panel": 0.0, "mp4": 0.0, "gif": 0.0, "png": 0.0}
        """Wall time [s] per stage: camera fit, 3D render, panel and compositing, MP4 (frames piped to ffmpeg and
        its close), GIF (downscale, palette mapping, writing), PNG key frames."""
        self._closed = False

    @property
    def video_fps(self) -> float | None:
        """Frame rate of the MP4 (the rate its frames were sampled at)."""
        return None if self._video_stride is None else self.fps / self._video_stride

    @property
    def gif_fps(self) -> float | None:
        """Sampled frame rate of the GIF."""
        return None if self._gif_stride is None else self.fps / self._gif_stride

    def _wanted(self, f: int) -> tuple[bool, bool, bool]:
        video = self._video_stride is not None and f % self._video_stride == 0
        gif = self._gif_stride is not None and f % self._gif_stride == 0
        png = (self._png_stride is not None and f % self._png_stride == 0) or bool(
            self._png_frames and f >= self._png_frames[0]
        )
        if png:
            while self._png_frames and f >= self._png_frames[0]:
                self._png_frames.pop(0)
        return video, gif, png

    def write_chunk(self, frames: np.ndarray, body_q: np.ndarray, phase: np.ndarray):
        """Keeps the frames of a chunk that any output needs (a :class:`~crowdrise.recorder.FrameRecorder` sink)."""
        if self._closed:
            raise RuntimeError("PreviewWriter is already finished")
        for k, f in enumerate(np.asarray(frames, dtype=np.int64)):
            wanted = self._wanted(int(f))
            if not any(wanted):
                continue
            q = np.array(body_q[k], dtype=np.float32)
            ph = np.array(phase[k], dtype=np.int32)
            if self._streaming:
                self._render(int(f), q, ph, wanted)
                continue
            self._kept.append((int(f), q, ph, wanted))
            self._kept_bytes += q.nbytes + ph.nbytes
            if self._kept_bytes > self.max_buffer_bytes:
                self._render_kept(margin=0.12)
                self._streaming = True

    @property
    def frames_pending(self) -> int:
        """Sampled frames kept and not yet rendered."""
        return len(self._kept)

    def _render_kept(self, margin: float = 0.04, progress: Callable[[int, int], None] | None = None):
        if not self._kept:
            return
        t0 = _time.perf_counter()
        # a few hundred frames bound the crowd's path well enough; a huge crowd takes fewer (a few million bodies)
        bodies = self.model.character_count * BODY_COUNT
        step = max(1, len(self._kept) // 600, math.ceil(len(self._kept) * bodies / 4_000_000))
        sample = [*self._kept[::step], self._kept[-1]]
        self.renderer.fit_camera(np.stack([k[1] for k in sample]), np.stack([k[2] for k in sample]), margin=margin)
        self.timings["fit"] += _time.perf_counter() - t0
        total = len(self._kept)
        for i, (f, q, ph, wanted) in enumerate(self._kept):
            self._render(f, q, ph, wanted)
            if progress is not None:
                progress(i + 1, total)
        self._kept = []
        self._kept_bytes = 0

    def _render(self, f: int, q: np.ndarray, ph: np.ndarray, wanted: tuple[bool, bool, bool]):
        video, gif, png = wanted
        r = self.renderer
        t0 = _time.perf_counter()
        scene = r.render_scene(q, ph)
        t1 = _time.perf_counter()
        state = r.panel_state(ph, f / self.fps)
        img = r.compose(scene, state) if (video or png) else None
        t2 = _time.perf_counter()
        self.timings["render"] += t1 - t0
        self.timings["panel"] += t2 - t1
        self.frames_rendered += 1
        if video:
            self._append_video(img)
            t3 = _time.perf_counter()
            self.timings["mp4"] += t3 - t2
            t2 = t3
        if gif:
            self._append_gif(r.compose(scene, state, scale=self.gif_scale))
            t3 = _time.perf_counter()
            self.timings["gif"] += t3 - t2
            t2 = t3
        if png:
            self._write_png(img, f)
            self.timings["png"] += _time.perf_counter() - t2

    def _append_video(self, img: np.ndarray):
        if self._video is None:
            import imageio

            self._video_tmp = _tmp_name(self.out_dir / f"{self.name}.mp4")
            self._video = imageio.get_writer(
                self._video_tmp,
                format="FFMPEG",
                mode="I",
                fps=self.video_fps,
                codec="libx264",
                quality=7,
                pixelformat="yuv420p",
                macro_block_size=2,
                ffmpeg_params=["-preset", "veryfast"],
            )
        self._video.append_data(img)

    def _append_gif(self, img: np.ndarray):
        from PIL import Image

        if self._gif_palette is None:
            self._gif_palette = self.renderer.gif_palette(img)
        self._gif_frames.append(Image.fromarray(img).quantize(palette=self._gif_palette, dither=Image.Dither.NONE))

    def _write_png(self, img: np.ndarray, frame: int):
        from PIL import Image

        path = self.out_dir / f"{self.name}_{frame:06d}.png"
        tmp = _tmp_name(path)
        Image.fromarray(img).save(tmp, compress_level=3)
        os.replace(tmp, path)
        self.pngs.append(path)

    def finish(self, progress: Callable[[int, int], None] | None = None) -> dict[str, Path]:
        """Renders the kept frames, closes the MP4 and writes the GIF; returns the written outputs by kind
        (``mp4``, ``gif``).

        Args:
            progress: Called as ``progress(done, total)`` after each kept frame is rendered.
        """
        out = {}
        if self._closed:
            raise RuntimeError("PreviewWriter is already finished")
        self._render_kept(progress=progress)
        self._closed = True
        if self._video is not None:
            t0 = _time.perf_counter()
            self._video.close()
            self._video = None
            out["mp4"] = self.out_dir / f"{self.name}.mp4"
            os.replace(self._video_tmp, out["mp4"])
            self.timings["mp4"] += _time.perf_counter() - t0
        if self._gif_frames:
            t0 = _time.perf_counter()
            out["gif"] = self.out_dir / f"{self.name}.gif"
            tmp = _tmp_name(out["gif"])
            duration_ms = 1000.0 * self._gif_stride / self.fps
            first, *rest = self._gif_frames
            first.save(tmp, save_all=True, append_images=rest, duration=duration_ms, loop=0, optimize=False)
            os.replace(tmp, out["gif"])
            self._gif_frames = []
            self.timings["gif"] += _time.perf_counter() - t0
        if self._owns_renderer:
            self.renderer.close()
        return out

    def abort(self):
        """Stops without producing the MP4 / GIF (key frames already written stay)."""
        self._closed = True
        self._kept = []
        if self._video is not None:
            self._video.close()
            self._video = None
            Path(self._video_tmp).unlink(missing_ok=True)
        self._gif_frames = []
