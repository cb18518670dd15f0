"""Streaming OpenUSD export of recorded crowds (skeletal or rigid layout), and stage validation.

The stage is Z-up, in meters and kilograms, one time code per frame. Every character is a prim under
``/World/Characters`` carrying its rise phase as a time-sampled ``crowdrise:phase`` int, its morphology as
``crowdrise:morphology:*`` and, after :meth:`UsdWriter.finish`, its metrics as ``crowdrise:<metric>``.

Layouts:

* ``"skel"`` (default): a ``SkelRoot`` with a ``Skeleton`` (one joint per body, topology from the body
  hierarchy, bind/rest pose from the rest layout), a ``SkelAnimation`` whose joint-local transforms are
  computed from the simulated world poses relative to each parent's world pose (ragdoll joints drift, so
  offsets are never assumed fixed), and one triangle mesh per body rigidly bound to its joint.
* ``"rigid"``: one ``Xform`` per body with time-sampled translate + orient ops and a Cube / Capsule / Sphere.

Time samples are written only where a character moved (more than ``tolerance``), plus the first and last frame;
before a change that follows skipped frames, the held value is written at the previous frame, so linear
interpolation between samples reproduces the held pose exactly.

``pxr`` is imported lazily; this module is importable without it.
"""

from __future__ import annotations

import colorsys
import math
import os
import uuid

import numpy as np

from .humanoid import BODY_NAMES, body_parent_index
from .model import RisePhase

__all__ = [
    "UsdWriter",
    "joint_local_transforms",
    "quat_conjugate",
    "quat_multiply",
    "quat_rotate",
    "shape_mesh",
    "validate_stage",
]

BODY_COUNT = len(BODY_NAMES)
_PARENT = np.array(body_parent_index())
_MORPHOLOGY_FIELDS = ("height", "mass", "leg_scale", "arm_scale", "torso_scale", "girth_scale", "strength")


# ---------------------------------------------------------------------------------------------- quaternions (xyzw)
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of quaternions stored (x, y, z, w) on the last axis."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion) of quaternions stored (x, y, z, w)."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0], dtype=q.dtype)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotates vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4) stored (x, y, z, w)."""
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def joint_local_transforms(body_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint-local transforms of every body relative to its parent body's world pose.

    Args:
        body_q: World body poses [m, quat xyzw], shape (..., 14, 7).

    Returns:
        ``(translations (..., 14, 3), rotations (..., 14, 4) xyzw)``; the root's are its world pose.
    """
    pos = body_q[..., 0:3].astype(np.float64)
    rot = body_q[..., 3:7].astype(np.float64)
    rot = rot / np.linalg.norm(rot, axis=-1, keepdims=True)
    parent = np.where(_PARENT < 0, 0, _PARENT)
    p_inv = quat_conjugate(rot[..., parent, :])
    local_t = quat_rotate(p_inv, pos - pos[..., parent, :])
    local_r = quat_multiply(p_inv, rot)
    root = _PARENT < 0
    local_t[..., root, :] = pos[..., root, :]
    local_r[..., root, :] = rot[..., root, :]
    return local_t, local_r


# ---------------------------------------------------------------------------------------------- shape meshes
def shape_mesh(shape, segments: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Triangulates a :class:`~crowdrise.humanoid.SegmentShape` in its body frame.

    Args:
        shape: The shape (box half extents, capsule (radius, half height) along Z, or sphere radius).
        segments: Segments around a capsule / sphere (latitude rings use half as many per hemisphere).

    Returns:
        ``(points (V, 3) float32 [m], triangles (F, 3) int32)``, outward (counter-clockwise) winding.
    """
    center = np.asarray(shape.center, dtype=np.float64)
    if shape.kind == "box":
        h = np.asarray(shape.size, dtype=np.float64)
        corners = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], dtype=np.float64)
        points = corners * h
        quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
        tris = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], dtype=np.int64)
    else:
        radius = float(shape.size[0])
        half = float(shape.size[1]) if shape.kind == "capsule" else 0.0
        points, tris = _round_mesh(radius, half, max(4, segments))
    tris = _orient_outward(points, tris)
    return (points + center).astype(np.float32), tris.astype(np.int32)


def _round_mesh(radius: float, half: float, segments: int) -> tuple[np.ndarray, np.ndarray]:
    n_h = max(2, segments // 4)
    rings = []  # (z, ring radius)
    for i in range(1, n_h + 1):
        th = i * math.pi / (2 * n_h)
        rings.append((half + radius * math.cos(th), radius * math.sin(th)))
    for i in range(0 if half > 0 else 1, n_h):
        th = math.pi / 2 + i * math.pi / (2 * n_h)
        rings.append((-half + radius * math.cos(th), radius * math.sin(th)))
    phi = np.arange(segments) * (2 * math.pi / segments)
    pts = [[0.0, 0.0, half + radius]]
    for z, r in rings:
        pts.extend(np.stack([r * np.cos(phi), r * np.sin(phi), np.full(segments, z)], axis=1).tolist())
    pts.append([0.0, 0.0, -half - radius])
    pts = np.array(pts)
    tris = []
    k = np.arange(segments)
    k1 = (k + 1) % segments
    first = 1
    tris.extend(np.stack([np.zeros(segments, int), first + k, first + k1], axis=1))
    for j in range(len(rings) - 1):
        u, lo = first + j * segments, first + (j + 1) * segments
        tris.extend(np.stack([u + k, lo + k, lo + k1], axis=1))
        tris.extend(np.stack([u + k, lo + k1, u + k1], axis=1))
    last = first + (len(rings) - 1) * segments
    south = len(pts) - 1
    tris.extend(np.stack([last + k, np.full(segments, south), last + k1], axis=1))
    return pts, np.array(tris, dtype=np.int64)


def _orient_outward(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    # All shapes are convex and centred on the origin: flip triangles whose normal points inwards.
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    normal = np.cross(b - a, c - a)
    inward = np.einsum("ij,ij->i", normal, (a + b + c) / 3.0) < 0.0
    tris = tris.copy()
    tris[inward] = tris[inward][:, [0, 2, 1]]
    return tris


def _joint_paths() -> list[str]:
    paths = []
    for b, name in enumerate(BODY_NAMES):
        p = _PARENT[b]
        paths.append(name if p < 0 else f"{paths[p]}/{name}")
    return paths


def _character_color(c: int) -> tuple[float, float, float]:
    # Golden-ratio hue walk, muted, so neighbouring characters differ.
    h = (c * 0.618034) % 1.0
    return colorsys.hsv_to_rgb(h, 0.35, 0.85)


# ---------------------------------------------------------------------------------------------- writer
class UsdWriter:
    """Streams recorded chunks into a USD stage, written atomically on :meth:`finish`.

    The stage is built in a temporary file next to ``path`` and moved over ``path`` by :meth:`finish`
    (``os.replace``), so an interrupted run never leaves a partial file; :meth:`abort` discards it.
    Usable as a :class:`~crowdrise.recorder.FrameRecorder` sink and as a context manager (aborts on error).

    Args:
        path: Output file (``.usd`` / ``.usdc``: binary crate, ``.usda``: text).
        model: The recorded :class:`~crowdrise.model.CrowdModel`.
        layout: ``"skel"`` (SkelRoot + Skeleton + SkelAnimation + bound meshes) or ``"rigid"`` (Xform per body).
        fps: Frames per second of the time codes (default: the model's ``physics_config.fps``).
        tolerance: Pose change [m or quaternion component] below which a frame's sample is skipped.
        segments: Tessellation of capsules and spheres (skel layout).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        model,
        *,
        layout: str = "skel",
        fps: float | None = None,
        tolerance: float = 1e-5,
        segments: int = 12,
    ):
        from pxr import Sdf, Usd, UsdGeom

        if layout not in ("skel", "rigid"):
            raise ValueError(f"layout must be 'skel' or 'rigid', got {layout!r}")
        self.path = os.fspath(path)
        ext = os.path.splitext(self.path)[1].lower()
        if ext not in (".usd", ".usdc", ".usda"):
            raise ValueError(f"USD path must end in .usd, .usdc or .usda: {self.path!r}")
        self.model = model
        self.layout = layout
        self.fps = float(fps if fps is not None else model.physics_config.fps)
        self.tolerance = float(tolerance)
        self.segments = int(segments)
        directory = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(directory, exist_ok=True)
        base = os.path.basename(self.path)
        self._tmp_path = os.path.join(directory, f".{base}.{uuid.uuid4().hex[:8]}.tmp{ext}")
        self.stage = Usd.Stage.CreateNew(self._tmp_path)
        self._layer = self.stage.GetRootLayer()
        self._closed = False

        stage = self.stage
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetMetadata("kilogramsPerUnit", 1.0)
        stage.SetTimeCodesPerSecond(self.fps)
        stage.SetFramesPerSecond(self.fps)
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        self._ground = UsdGeom.Mesh.Define(stage, "/World/Ground")
        self._ground.CreateFaceVertexCountsAttr([4])
        self._ground.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
        self._ground.CreateDisplayColorAttr([(0.55, 0.55, 0.52)])
        self._ground.CreateDoubleSidedAttr(True)
        self._set_ground(np.array([-5.0, -5.0]), np.array([5.0, 5.0]))
        UsdGeom.Scope.Define(stage, "/World/Characters")

        n = model.character_count
        self._char_paths = [Sdf.Path(f"/World/Characters/char_{c:05d}") for c in range(n)]
        self._phase_paths = []
        self._vis_paths = []  # a quarantined character is hidden from its quarantine frame on (it is parked away)
        self._pose_paths: list[list] = []
        for c in range(n):
            root = self._define_skel(c) if layout == "skel" else self._define_rigid(c)
            prim = root.GetPrim()
            attr = prim.CreateAttribute("crowdrise:phase", Sdf.ValueTypeNames.Int, custom=True)
            self._phase_paths.append(attr.GetPath())
            self._vis_paths.append(UsdGeom.Imageable(prim).CreateVisibilityAttr().GetPath())
            morph = model.morphologies[c] if model.morphologies else model.layouts[c].morphology
            for name in _MORPHOLOGY_FIELDS:
                prim.CreateAttribute(f"crowdrise:morphology:{name}", Sdf.ValueTypeNames.Float, custom=True).Set(
                    float(getattr(morph, name))
                )

        # Per-character streaming state: last written pose / frame, and the previous frame seen.
        self._last_q = np.zeros((n, BODY_COUNT, 7), dtype=np.float32)
        self._last_frame = np.full(n, -1, dtype=np.int64)
        self._prev_q = np.zeros((n, BODY_COUNT, 7), dtype=np.float32)
        self._prev_frame = np.full(n, -1, dtype=np.int64)
        self._last_phase = np.full(n, -1, dtype=np.int64)
        self._last_phase_frame = np.full(n, -1, dtype=np.int64)
        self._prev_phase = np.zeros(n, dtype=np.int64)
        self._first_frame: int | None = None
        self._end_frame: int | None = None
        self._lo = np.full(2, np.inf)
        self._hi = np.full(2, -np.inf)
        self.samples_written = 0
        """Pose samples written (one per character and written frame)."""

    # ------------------------------------------------------------------ prim definitions
    def _set_ground(self, lo: np.ndarray, hi: np.ndarray):
        pts = [(lo[0], lo[1], 0.0), (hi[0], lo[1], 0.0), (hi[0], hi[1], 0.0), (lo[0], hi[1], 0.0)]
        self._ground.CreatePointsAttr(pts)
        self._ground.CreateExtentAttr([(lo[0], lo[1], 0.0), (hi[0], hi[1], 0.0)])

    def _define_skel(self, c: int):
        from pxr import Gf, UsdGeom, UsdSkel, Vt

        stage = self.stage
        layout = self.model.layouts[c]
        path = self._char_paths[c]
        root = UsdSkel.Root.Define(stage, path)
        skel = UsdSkel.Skeleton.Define(stage, path.AppendChild("Skeleton"))
        anim = UsdSkel.Animation.Define(stage, path.AppendChild("Animation"))
        joints = _joint_paths()
        origin = np.asarray(layout.body_origin, dtype=np.float64)
        bind = [Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(*map(float, origin[b]))) for b in range(BODY_COUNT)]
        rest_local = origin - np.where(_PARENT[:, None] < 0, 0.0, origin[np.maximum(_PARENT, 0)])
        rest = [Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(*map(float, rest_local[b]))) for b in range(BODY_COUNT)]
        skel.CreateJointsAttr(joints)
        skel.CreateJointNamesAttr(list(BODY_NAMES))
        skel.CreateBindTransformsAttr(Vt.Matrix4dArray(bind))
        skel.CreateRestTransformsAttr(Vt.Matrix4dArray(rest))
        anim.CreateJointsAttr(joints)
        anim.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1.0, 1.0, 1.0)] * BODY_COUNT))
        translations = anim.CreateTranslationsAttr()
        rotations = anim.CreateRotationsAttr()
        UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
        UsdSkel.BindingAPI.Apply(root.GetPrim()).CreateSkeletonRel().SetTargets([skel.GetPath()])
        color = _character_color(c)
        geom = UsdGeom.Scope.Define(stage, path.AppendChild("Geom")).GetPath()
        for b, shape in enumerate(layout.shapes):
            points, tris = shape_mesh(shape, self.segments)
            mesh = UsdGeom.Mesh.Define(stage, geom.AppendChild(BODY_NAMES[b]))
            mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(tris)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tris.reshape(-1)))
            mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([points.min(axis=0), points.max(axis=0)])))
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            mesh.CreateDisplayColorAttr([color])
            binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
            binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([b]))
            binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
            binding.CreateGeomBindTransformAttr(bind[b])
        self._pose_paths.append([translations.GetPath(), rotations.GetPath()])
        return root

    def _define_rigid(self, c: int):
        from pxr import Gf, UsdGeom

        stage = self.stage
        layout = self.model.layouts[c]
        path = self._char_paths[c]
        root = UsdGeom.Xform.Define(stage, path)
        color = [_character_color(c)]
        paths = []
        for b, shape in enumerate(layout.shapes):
            body = UsdGeom.Xform.Define(stage, path.AppendChild(BODY_NAMES[b]))
            translate = body.AddTranslateOp(UsdGeom.XformOp.PrecisionFloat)
            orient = body.AddOrientOp(UsdGeom.XformOp.PrecisionFloat)
            paths.append((translate.GetAttr().GetPath(), orient.GetAttr().GetPath()))
            gpath = body.GetPath().AppendChild("Geom")
            if shape.kind == "box":
                gprim = UsdGeom.Cube.Define(stage, gpath)
                gprim.CreateSizeAttr(2.0)
                gprim.CreateExtentAttr([(-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)])
            elif shape.kind == "capsule":
                r, hh = float(shape.size[0]), float(shape.size[1])
                gprim = UsdGeom.Capsule.Define(stage, gpath)
                gprim.CreateRadiusAttr(r)
                gprim.CreateHeightAttr(2.0 * hh)
                gprim.CreateAxisAttr(UsdGeom.Tokens.z)
                gprim.CreateExtentAttr([(-r, -r, -hh - r), (r, r, hh + r)])
            else:
                r = float(shape.size[0])
                gprim = UsdGeom.Sphere.Define(stage, gpath)
                gprim.CreateRadiusAttr(r)
                gprim.CreateExtentAttr([(-r, -r, -r), (r, r, r)])
            gprim.AddTranslateOp().Set(Gf.Vec3d(*map(float, shape.center)))
            if shape.kind == "box":
                gprim.AddScaleOp().Set(Gf.Vec3f(*map(float, shape.size)))
            gprim.CreateDisplayColorAttr(color)
        self._pose_paths.append(paths)
        return root

    # ------------------------------------------------------------------ samples
    def _write_pose(self, c: int, frame: int, q: np.ndarray, local: tuple | None = None):
        layer = self._layer
        t = float(frame)
        if self.layout == "skel":
            from pxr import Vt

            local_t, local_r = local if local is not None else joint_local_transforms(q)
            tr_path, rot_path = self._pose_paths[c]
            layer.SetTimeSample(tr_path, t, Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(local_t, dtype=np.float32)))
            layer.SetTimeSample(rot_path, t, Vt.QuatfArray.FromNumpy(np.ascontiguousarray(local_r, dtype=np.float32)))
        else:
            from pxr import Gf

            qn = q[:, 3:7] / np.linalg.norm(q[:, 3:7], axis=1, keepdims=True)
            for b, (tr_path, rot_path) in enumerate(self._pose_paths[c]):
                layer.SetTimeSample(tr_path, t, Gf.Vec3f(*map(float, q[b, 0:3])))
                x, y, z, w = map(float, qn[b])
                layer.SetTimeSample(rot_path, t, Gf.Quatf(w, x, y, z))
        self.samples_written += 1

    def write_chunk(self, frames: np.ndarray, body_q: np.ndarray, phase: np.ndarray):
        """Appends recorded frames (a :class:`~crowdrise.recorder.FrameRecorder` sink).

        Args:
            frames: Increasing frame indices, shape (k,); time code = frame index.
            body_q: World body poses [m, quat xyzw], shape (k, character_count, 14, 7).
            phase: :class:`~crowdrise.model.RisePhase` per frame and character, shape (k, character_count).
        """
        from pxr import Sdf, UsdGeom

        if self._closed:
            raise RuntimeError("UsdWriter is already finished or aborted")
        frames = np.asarray(frames, dtype=np.int64)
        body_q = np.asarray(body_q, dtype=np.float32)
        phase = np.asarray(phase, dtype=np.int64)
        n = self.model.character_count
        if body_q.shape != (len(frames), n, BODY_COUNT, 7) or phase.shape != (len(frames), n):
            raise ValueError(f"chunk shapes {body_q.shape} / {phase.shape} do not match {len(frames)} frames × {n}")
        if len(frames) == 0:
            return
        if self._first_frame is None:
            self._first_frame = int(frames[0])
        self._end_frame = int(frames[-1])
        live = phase != int(RisePhase.QUARANTINED)  # parked far away: not part of the scene's extent
        if live.any():
            xy = body_q[..., 0:2][live].reshape(-1, 2)
            self._lo = np.minimum(self._lo, xy.min(axis=0))
            self._hi = np.maximum(self._hi, xy.max(axis=0))
        # Joint-local transforms for the whole chunk at once (skel layout).
        local_t, local_r = joint_local_transforms(body_q) if self.layout == "skel" else (None, None)
        with Sdf.ChangeBlock():
            for k, f in enumerate(frames):
                q = body_q[k]
                moved = np.abs(q - self._last_q).max(axis=(1, 2)) > self.tolerance
                write = moved | (self._last_frame < 0)
                for c in np.flatnonzero(write):
                    if self._prev_frame[c] > self._last_frame[c]:
                        self._write_pose(c, int(self._prev_frame[c]), self._prev_q[c])
                    local = None if local_t is None else (local_t[k, c], local_r[k, c])
                    self._write_pose(c, int(f), q[c], local)
                    self._last_q[c] = q[c]
                    self._last_frame[c] = f
                self._prev_q[:] = q
                self._prev_frame[:] = f
                changed = np.flatnonzero(phase[k] != self._last_phase)
                for c in changed:
                    self._layer.SetTimeSample(self._phase_paths[c], float(f), int(phase[k, c]))
                    self._last_phase_frame[c] = f
                    quarantined = phase[k, c] == int(RisePhase.QUARANTINED)
                    if quarantined and self._last_phase[c] >= 0:
                        # visible up to the frame before (held values would otherwise hide it from the start)
                        self._layer.SetTimeSample(self._vis_paths[c], float(f - 1), UsdGeom.Tokens.inherited)
                    if quarantined or self._last_phase[c] == int(RisePhase.QUARANTINED):
                        token = UsdGeom.Tokens.invisible if quarantined else UsdGeom.Tokens.inherited
                        self._layer.SetTimeSample(self._vis_paths[c], float(f), token)
                self._last_phase[changed] = phase[k, changed]
                self._prev_phase[:] = phase[k]

    def finish(self, metrics: dict | None = None):
        """Writes the last samples, the time range and metrics, saves, and moves the file into place.

        Args:
            metrics: Per-character metrics (name -> array of shape (character_count,)), e.g.
                :meth:`crowdrise.CrowdSimulator.metrics`; stored as ``crowdrise:<name>`` floats.
        """
        from pxr import Sdf

        if self._closed:
            raise RuntimeError("UsdWriter is already finished or aborted")
        with Sdf.ChangeBlock():
            for c in range(self.model.character_count):
                if self._prev_frame[c] > self._last_frame[c]:
                    self._write_pose(c, int(self._prev_frame[c]), self._prev_q[c])
                if self._prev_frame[c] > self._last_phase_frame[c] >= 0:
                    t = float(self._prev_frame[c])
                    self._layer.SetTimeSample(self._phase_paths[c], t, int(self._prev_phase[c]))
        start = self._first_frame if self._first_frame is not None else 0
        end = self._end_frame if self._end_frame is not None else start
        self.stage.SetStartTimeCode(float(start))
        self.stage.SetEndTimeCode(float(end))
        if np.all(np.isfinite(self._lo)):
            margin = 2.0
            self._set_ground(self._lo - margin, self._hi + margin)
        if metrics:
            self._write_metrics(metrics)
        self._layer.Save()
        self._closed = True
        self.stage = None
        self._layer = None
        # on disk before the rename, so a crash right after it cannot leave an empty crowd.usd in place
        fd = os.open(self._tmp_path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(self._tmp_path, self.path)

    def _write_metrics(self, metrics: dict):
        from pxr import Sdf

        for name, values in metrics.items():
            values = np.asarray(values, dtype=np.float64).reshape(-1)
            if values.shape[0] != self.model.character_count:
                raise ValueError(f"metric {name!r} has {values.shape[0]} values, expected {self.model.character_count}")
            for c, v in enumerate(values):
                prim = self.stage.GetPrimAtPath(self._char_paths[c])
                prim.CreateAttribute(f"crowdrise:{name}", Sdf.ValueTypeNames.Float, custom=True).Set(float(v))

    def abort(self):
        """Discards the stage and its temporary file; ``path`` is left untouched."""
        if self._closed:
            return
        self._closed = True
        self.stage = None
        self._layer = None
        try:
            os.remove(self._tmp_path)
        except FileNotFoundError:
            pass

    def __enter__(self) -> UsdWriter:
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.abort()
        elif not self._closed:
            self.finish()


# ---------------------------------------------------------------------------------------------- validation
def validate_stage(path: str | os.PathLike, *, include_warnings: bool = False) -> list[str]:
    """Runs every registered ``UsdValidation`` validator (what ``usdchecker`` runs) on a stage.

    Args:
        path: A USD file.
        include_warnings: Also report warnings (errors only by default).

    Returns:
        One string per problem found; empty if the stage is valid.
    """
    from pxr import Usd, UsdValidation

    stage = Usd.Stage.Open(os.fspath(path))
    if stage is None:
        return [f"cannot open {os.fspath(path)!r}"]
    registry = UsdValidation.ValidationRegistry()
    context = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
    wanted = {UsdValidation.ValidationErrorType.Error}
    if include_warnings:
        wanted.add(UsdValidation.ValidationErrorType.Warn)
    return [e.GetErrorAsString() for e in context.Validate(stage) if e.GetType() in wanted]
