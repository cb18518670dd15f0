"""Builds a :class:`~crowdrise.model.CrowdModel`: characters, layouts, perturbation events, ground."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import newton
import numpy as np
import warp as wp
from newton.geometry import compute_inertia_shape

from .character import ContactMaterial, add_character_articulation
from .config import SOLVERS, DetectionConfig, DriveConfig, PhysicsConfig, RiseStyle
from .humanoid import DOF_NAMES, LIMB_LENGTH_NAMES, Morphology, character_layout
from .model import CrowdModel, EventKind, RisePhase
from .rise_params import RISE_PARAMETERS, RiseParams, RiseParamSet, load_rise_params

__all__ = ["CharacterSpec", "CrowdBuilder", "Event"]


@dataclass(frozen=True)
class CharacterSpec:
    """Placement of one character."""

    morphology: Morphology
    position: tuple[float, float]
    """Ground position of the pelvis [m]."""
    heading: float
    """Facing direction, radians about +Z from +X."""
    drop_height: float | None
    """None: start standing. Otherwise drop the character in a random orientation and pose with its lowest
    point this high above the ground [m], so it lands in a random fallen configuration."""
    seed: int
    """Seed of the random drop pose."""
    style: RiseStyle | None = None
    """Rise style of this character (None: the builder's)."""
    lying: str | None = None
    """With ``drop_height``: drop lying ``"prone"``, ``"supine"`` or on the ``"side"`` instead of in a random
    orientation."""
    pose: tuple = ()
    """(dof name, angle [rad]) pairs of a standing character's start pose; the trunk is pitched so the left
    foot is flat, and the body is lowered onto the ground."""
    start_phase: str | None = None
    """``"lifting"``: start in the rise's phase 2 (e.g. from a crouch, the paper's arm-less rise)."""
    rise_params: RiseParams | RiseParamSet | None = None
    """Rise controller parameters of this character (None: the builder's)."""


@dataclass(frozen=True)
class Event:
    """A user-specified perturbation (host copy)."""

    kind: EventKind
    time: float
    duration: float
    character: int = -1
    body: int = 0
    vector: tuple[float, float, float] = (0.0, 0.0, 0.0)
    magnitude: float = 0.0
    radius: float = 0.0


def _rise_params(value) -> RiseParams | RiseParamSet:
    """What the builder accepts as rise parameters, validated: a :class:`RiseParamSet` (body-dependent), a
    :class:`RiseParams`, a mapping name → value, a full row in column order, or a name or file for
    :func:`load_rise_params` (``"tuned"``, ``"untuned"``, a path)."""
    if isinstance(value, str):
        return load_rise_params(value)
    if isinstance(value, (RiseParams, RiseParamSet)):
        return value
    if isinstance(value, Mapping):
        return RiseParams(value)
    return RiseParams.from_row(value)


class CrowdBuilder:
    """Collects characters and events, then :meth:`finalize` builds the immutable :class:`CrowdModel`.

    Example::

        builder = crowdrise.CrowdBuilder()
        builder.add_character_grid(16, spacing=1.5)
        builder.add_blast(center=(0, 0, 0.5), time=0.5, magnitude=60.0, radius=6.0)
        model = builder.finalize(device="cpu")
    """

    def __init__(
        self,
        physics: PhysicsConfig | None = None,
        drive: DriveConfig | None = None,
        detection: DetectionConfig | None = None,
        style: RiseStyle | None = None,
        *,
        seed: int = 0,
        rise_params: RiseParamSet | RiseParams | Mapping[str, float] | str | None = None,
        rise: bool = True,
        com_mapping: str = "whole_body",
    ):
        self.physics = physics or PhysicsConfig()
        self.drive = drive or DriveConfig()
        self.detection = detection or DetectionConfig()
        self.style = style or RiseStyle()
        # the packaged tuned set unless told otherwise ("untuned", a file, a set or a mapping)
        self.rise_params = _rise_params("tuned" if rise_params is None else rise_params)
        self.rise = bool(rise)
        if com_mapping not in ("hip_midpoint", "whole_body"):
            raise ValueError(f"com_mapping = {com_mapping!r}; allowed: 'hip_midpoint', 'whole_body'")
        self.com_mapping = com_mapping
        if self.physics.solver not in SOLVERS:
            raise ValueError(f"physics.solver = {self.physics.solver!r}; allowed: {', '.join(SOLVERS)}")
        self.characters: list[CharacterSpec] = []
        self.events: list[Event] = []
        self.rng = np.random.default_rng(seed)

    def _rise_rows(self) -> np.ndarray:
        """Every character's rise parameter row: its own parameters, or the builder's (per body if a set)."""
        rows = np.empty((len(self.characters), len(RISE_PARAMETERS)), dtype=np.float32)
        shared = [i for i, s in enumerate(self.characters) if s.rise_params is None]
        base = self.rise_params
        if isinstance(base, RiseParamSet):
            rows[shared] = base.rows([self.characters[i].morphology for i in shared])
        else:
            rows[shared] = base.row()
        for i, spec in enumerate(self.characters):
            p = spec.rise_params
            if p is not None:
                rows[i] = p.rows([spec.morphology])[0] if isinstance(p, RiseParamSet) else p.row()
        return rows

    @property
    def character_count(self) -> int:
        return len(self.characters)

    # ---------------------------------------------------------------- characters
    def add_character(
        self,
        morphology: Morphology | None = None,
        *,
        position: tuple[float, float] = (0.0, 0.0),
        heading: float = 0.0,
        drop_height: float | None = None,
        seed: int | None = None,
        style: RiseStyle | None = None,
        lying: str | None = None,
        pose: dict[str, float] | None = None,
        start_phase: str | None = None,
        rise_params: RiseParamSet | RiseParams | Mapping[str, float] | np.ndarray | str | None = None,
    ) -> int:
        """Adds one character and returns its index.

        Args:
            morphology: Body proportions (default: the 1.75 m, 70 kg average adult).
            position: Ground position [m].
            heading: Facing direction [rad about +Z].
            drop_height: If given, spawn in a random orientation and pose with the lowest point this high above
                the ground [m] and let it fall. 0.02–10.
            seed: Seed of the random drop pose (default: drawn from the builder's generator).
            style: Rise style (default: the builder's).
            lying: Drop lying ``"prone"``, ``"supine"`` or on the ``"side"`` (needs ``drop_height``).
            pose: Start joint angles by DoF name [rad] (standing characters; the trunk is pitched so the left
                foot is flat and the body is lowered so its lowest point rests on the ground).
            start_phase: ``"lifting"`` starts the character in the rise's phase 2, ``"crawling"`` in phase 1 with its
                hands and feet planted where they are (needs ``rise=True``; for testing one phase in isolation).
            rise_params: This character's rise controller parameters: a :class:`~crowdrise.RiseParams`, a mapping
                of parameter name to value (the others keep their defaults), a full row in column order, a
                :class:`~crowdrise.RiseParamSet`, or ``"tuned"`` / ``"untuned"`` / a parameter file (default: the
                builder's).
        """
        if drop_height is not None and not (0.02 <= drop_height <= 10.0):
            raise ValueError(f"drop_height = {drop_height} m is outside [0.02, 10]")
        if lying is not None and (lying not in _LYING or drop_height is None):
            raise ValueError(f"lying = {lying!r} needs a drop_height and one of {', '.join(_LYING)}")
        for name in pose or {}:
            if name not in DOF_NAMES:
                raise ValueError(f"pose: unknown DoF {name!r}; DoFs: {', '.join(DOF_NAMES)}")
        if start_phase not in (None, "lifting", "crawling"):
            raise ValueError(f"start_phase = {start_phase!r}; allowed: 'lifting', 'crawling'")
        spec = CharacterSpec(
            morphology or Morphology(),
            (float(position[0]), float(position[1])),
            float(heading),
            drop_height,
            int(self.rng.integers(2**31)) if seed is None else int(seed),
            style,
            lying,
            tuple(sorted((pose or {}).items())),
            start_phase,
            None if rise_params is None else _rise_params(rise_params),
        )
        self.characters.append(spec)
        return len(self.characters) - 1

    def add_character_grid(
        self, count: int, *, spacing: float = 1.5, morphologies=None, origin=(0.0, 0.0), heading: float = 0.0, **kw
    ) -> list[int]:
        """Adds ``count`` characters on a square grid centred on ``origin``.

        Args:
            morphologies: None, one Morphology, a sequence of ``count``, or a callable ``(rng, i) -> Morphology``.
        """
        _check_count(count)
        cols = max(1, math.ceil(math.sqrt(count)))
        rows = math.ceil(count / cols)
        ids = []
        for i in range(count):
            r, c = divmod(i, cols)
            pos = (origin[0] + (c - 0.5 * (cols - 1)) * spacing, origin[1] + (r - 0.5 * (rows - 1)) * spacing)
            ids.append(self.add_character(self._morph(morphologies, i), position=pos, heading=heading, **kw))
        return ids

    def add_character_disc(
        self, count: int, *, radius: float, min_distance: float = 1.0, morphologies=None, origin=(0.0, 0.0), **kw
    ) -> list[int]:
        """Adds ``count`` characters at random positions in a disc, at least ``min_distance`` apart, random headings."""
        _check_count(count)
        if count * (min_distance**2) > 1.5 * radius * radius:  # random packing fills ~55 % of the disc
            raise ValueError(f"{count} characters {min_distance} m apart do not fit in a disc of radius {radius} m")
        pts = sample_disc(self.rng, count, radius, min_distance)
        ids = []
        for i, p in enumerate(pts):
            h = float(self.rng.uniform(-math.pi, math.pi))
            ids.append(
                self.add_character(
                    self._morph(morphologies, i), position=(origin[0] + p[0], origin[1] + p[1]), heading=h, **kw
                )
            )
        return ids

    def _morph(self, morphologies, i: int) -> Morphology:
        if morphologies is None:
            return Morphology()
        if isinstance(morphologies, Morphology):
            return morphologies
        if callable(morphologies):
            return morphologies(self.rng, i)
        return morphologies[i]

    # ---------------------------------------------------------------- events
    def add_push(
        self,
        *,
        time: float,
        force: tuple[float, float, float],
        duration: float = 0.1,
        character: int = -1,
        body: str | int = "chest",
    ):
        """Pushes one body of one character (or of all characters with ``character=-1``).

        Args:
            time: Start time [s].
            force: World-frame force [N], applied at the body's centre of mass.
            duration: How long the force acts [s] (impulse = force · duration).
            character: Target character index, -1 for all.
            body: Body name or index within the character.
        """
        from .humanoid import BODY_NAMES

        b = BODY_NAMES.index(body) if body in BODY_NAMES else (int(body) if not isinstance(body, str) else -1)
        if not 0 <= b < len(BODY_NAMES):
            raise ValueError(f"push body {body!r} does not exist; bodies: {', '.join(BODY_NAMES)}")
        _check_time(time, duration)
        self.events.append(
            Event(EventKind.PUSH, float(time), float(duration), int(character), b, tuple(map(float, force)))
        )

    def add_blast(self, *, center, time: float, magnitude: float, radius: float, duration: float = 0.1):
        """A radial blast: every body within ``radius`` of ``center`` gets ``magnitude · (1 − d/radius)``
        newtons per kilogram of its mass, pointing away from the centre, for ``duration`` seconds."""
        _check_time(time, duration)
        if radius <= 0 or magnitude < 0:
            raise ValueError(f"blast radius must be > 0 and magnitude >= 0 (got {radius}, {magnitude})")
        self.events.append(
            Event(
                EventKind.BLAST,
                float(time),
                float(duration),
                -1,
                0,
                tuple(map(float, center)),
                float(magnitude),
                float(radius),
            )
        )

    # ---------------------------------------------------------------- finalize
    def finalize(self, device: str | None = None) -> CrowdModel:
        """Builds the newton model and the per-character arrays on ``device``."""
        if not self.characters:
            raise ValueError("the crowd has no characters")
        device = wp.get_device(device)
        cfg = self.physics
        drive = self.drive
        material = ContactMaterial(mu=cfg.friction)

        scene = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, cfg.gravity))
        # Build the nominal character once, replicate it in one batched pass, then rewrite the per-character
        # geometry, mass properties, joint anchors and drive parameters in the builder's flat lists. Building
        # one articulation per distinct morphology instead costs ~30 ms each (30 s for 1,024 characters).
        nominal = character_layout(Morphology())
        kp0, kd0 = drive_gains(nominal, drive, cfg.dt)
        template = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, cfg.gravity))
        add_character_articulation(template, nominal, material=material, drive_ke=np.zeros_like(kp0), drive_kd=kd0)
        n = len(self.characters)
        scene.replicate(template, n, separate_worlds=not cfg.shared_world)
        cache: dict[Morphology, tuple] = {}
        layouts = []
        gains = []
        for spec in self.characters:
            if spec.morphology not in cache:
                layout = character_layout(spec.morphology)
                cache[spec.morphology] = (layout, *drive_gains(layout, drive, cfg.dt), _mass_properties(layout))
            layouts.append(cache[spec.morphology][0])
            gains.append(cache[spec.morphology][1:3])
        _patch_characters(scene, [cache[s.morphology] for s in self.characters])
        scene.add_ground_plane(cfg=newton.ModelBuilder.ShapeConfig(mu=cfg.friction, ke=2.0e4, kd=500.0))
        scene.rigid_contact_max = cfg.rigid_contact_max or 128 * n
        physics = scene.finalize(device=device)

        model = CrowdModel()
        model.physics = physics
        model.device = device
        model.character_count = n
        model.physics_config = cfg
        model.drive_config = drive
        model.detection_config = self.detection
        model.morphologies = [s.morphology for s in self.characters]
        model.layouts = layouts

        def arr(values, dtype=float):
            return wp.array(np.asarray(values), dtype=dtype, device=device)

        model.character_height = arr([s.morphology.height for s in self.characters])
        model.character_mass = arr([lay.total_mass for lay in layouts])
        model.character_stand_pelvis_height = arr([lay.stand_pelvis_height for lay in layouts])
        model.character_limb_length = arr([[lay.limb_lengths[k] for k in LIMB_LENGTH_NAMES] for lay in layouts])
        model.body_mass = arr([lay.body_mass for lay in layouts])
        model.body_half_extent = arr([[s.size for s in lay.shapes] for lay in layouts], wp.vec3)
        model.body_shape_offset = arr([[s.center for s in lay.shapes] for lay in layouts], wp.vec3)
        model.dof_torque_limit = arr([lay.dof_torque_limit for lay in layouts])
        model.dof_kp = arr([g[0] for g in gains])
        model.dof_kd = arr([g[1] for g in gains])
        model.character_style_phase = arr(
            [np.random.default_rng([s.seed, 7]).uniform(0.0, 2.0 * math.pi) for s in self.characters]
        )
        model.rise_params = arr(self._rise_rows())
        model.style = arr([(s.style or self.style).values() for s in self.characters])
        model.rise_enabled = self.rise
        model.com_mapping = 1 if self.com_mapping == "whole_body" else 0
        model.dof_lower = arr([lay.dof_lower for lay in layouts])
        model.dof_upper = arr([lay.dof_upper for lay in layouts])
        assert physics.body_count == n * CrowdModel.body_count and physics.joint_dof_count == n * CrowdModel.qd_count

        # Initial configuration: root pose per character; dropped characters get a random pose.
        q = physics.joint_q.numpy().reshape(n, CrowdModel.coord_count)
        phase = np.full(n, int(RisePhase.STANDING), dtype=np.int32)
        for i, (spec, lay) in enumerate(zip(self.characters, layouts, strict=True)):
            rng = np.random.default_rng(spec.seed)
            if spec.drop_height is None:
                rot = _quat_about_z(spec.heading)
                z = lay.stand_pelvis_height + material.skin  # stand on the collision skin
                if spec.pose:
                    for name, angle in spec.pose:
                        k = DOF_NAMES.index(name)
                        q[i, 7 + k] = np.clip(angle, lay.dof_lower[k], lay.dof_upper[k])
                    # pitch the pelvis so the left sole is flat: hip flexion − knee flexion + ankle flexion
                    d = {n: q[i, 7 + DOF_NAMES.index(n)] for n in ("hip_flex_l", "knee_l", "ankle_flex_l")}
                    pitch = d["hip_flex_l"] - d["knee_l"] + d["ankle_flex_l"]
                    lean = (0.0, math.sin(0.5 * pitch), 0.0, math.cos(0.5 * pitch))
                    rot = _quat_mul(_quat_about_z(spec.heading), lean)
                if spec.start_phase is not None:
                    phase[i] = int(RisePhase[spec.start_phase.upper()])
            else:
                lo, hi = lay.dof_lower, lay.dof_upper
                if spec.lying is None:
                    rot = _random_quat(rng)
                    q[i, 7:] = np.clip(rng.uniform(lo, hi) * 0.4, lo, hi)
                else:
                    rot = _lying_quat(spec.lying, spec.heading)
                    q[i, 7:] = np.clip(rng.uniform(lo, hi) * 0.12, lo, hi)
                z = spec.drop_height
                phase[i] = int(RisePhase.FALLING)
            q[i, 0:3] = (spec.position[0], spec.position[1], z)
            q[i, 3:7] = rot
        physics.joint_q.assign(q.reshape(-1))
        dropped = [i for i, spec in enumerate(self.characters) if spec.drop_height is not None or spec.pose]
        if dropped:
            # drop_height is the clearance of the lowest point (posed characters: the skin): lift or lower
            # each such character to it.
            from .measure import lowest_point

            state = physics.state()
            newton.eval_fk(physics, physics.joint_q, physics.joint_qd, state)
            body_q = state.body_q.numpy().reshape(n, CrowdModel.body_count, 7)
            for i in dropped:
                clearance = self.characters[i].drop_height
                if clearance is None:
                    clearance = material.skin
                q[i, 2] += clearance - lowest_point(body_q[i], layouts[i])
            physics.joint_q.assign(q.reshape(-1))
        model.initial_phase = phase

        ev = self.events
        model.events = list(ev)
        model.event_count = len(ev)
        model.event_kind = arr([int(e.kind) for e in ev] or [0], wp.int32)
        model.event_character = arr([e.character for e in ev] or [-1], wp.int32)
        model.event_body = arr([e.body for e in ev] or [0], wp.int32)
        model.event_time = arr([e.time for e in ev] or [0.0])
        model.event_duration = arr([e.duration for e in ev] or [0.0])
        model.event_vector = arr([e.vector for e in ev] or [(0.0, 0.0, 0.0)], wp.vec3)
        model.event_magnitude = arr([e.magnitude for e in ev] or [0.0])
        model.event_radius = arr([e.radius for e in ev] or [0.0])
        for e in ev:
            if e.character >= n:
                raise ValueError(f"push targets character {e.character}, but the crowd has {n}")
        return model


def sample_disc(rng: np.random.Generator, count: int, radius: float, min_distance: float) -> list[np.ndarray]:
    """``count`` random points in a disc of ``radius`` [m], at least ``min_distance`` [m] apart (dart throwing
    against the last 400 accepted points). Raises ValueError when they cannot be placed."""
    pts: list[np.ndarray] = []
    tries = 0
    while len(pts) < count:
        tries += 1
        if tries > 200 * count + 1000:
            raise ValueError(f"could not place {count} characters {min_distance:g} m apart in radius {radius:g} m")
        p = rng.uniform(-radius, radius, 2)
        if p @ p > radius * radius or any(np.sum((p - q) ** 2) < min_distance**2 for q in pts[-400:]):
            continue
        pts.append(p)
    return pts


def drive_gains(layout, drive: DriveConfig, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """PD gains of one character: ``kp = (2π f)^2 I`` on the driven inertia, capped so the explicit spring
    stays stable for the light side at ``dt`` (ω_light · dt ≤ 0.9), and a passive damping that critically
    damps the light side (the solver integrates it implicitly)."""
    omega = 2.0 * math.pi * drive.stiffness_hz
    light = layout.dof_inertia_light
    kp = np.minimum(omega * omega * layout.dof_inertia, 0.1 * light / (dt * dt))
    kd = 2.0 * drive.damping_ratio * np.sqrt(kp * light)
    return kp, kd


def _mass_properties(layout) -> list[tuple[float, tuple, np.ndarray]]:
    """(mass, com, inertia about com) of each body's shape, computed with newton's own shape formulas."""
    out = []
    for shape in layout.shapes:
        kind = {"box": newton.GeoType.BOX, "capsule": newton.GeoType.CAPSULE, "sphere": newton.GeoType.SPHERE}[
            shape.kind
        ]
        m, _, inertia = compute_inertia_shape(kind, wp.vec3(*shape.size), None, shape.density)
        out.append((float(m), shape.center, inertia, kind))
    return out


def shape_bounding_radius(kind: int, size) -> float:
    """Radius of the sphere about a shape's origin that encloses it [m]: what newton's broad phase reads from
    ``shape_collision_radius``. newton computes it in ``add_shape_*`` with a private helper (no public equivalent
    in newton 1.8 or 1.9); this is the same formula for the three primitives crowdrise uses, so a shape rescaled
    after replication gets the radius newton would have given it (tests/test_model.py checks the two agree).

    Args:
        kind: ``newton.GeoType.BOX``, ``CAPSULE`` or ``SPHERE``.
        size: Box half extents, capsule (radius, half height), or sphere (radius,) [m].
    """
    if kind == newton.GeoType.SPHERE:
        return abs(float(size[0]))
    if kind == newton.GeoType.BOX:
        return float(np.linalg.norm(np.abs(np.asarray(size, dtype=np.float64))))
    if kind == newton.GeoType.CAPSULE:
        return abs(float(size[0])) + abs(float(size[1]))
    raise ValueError(f"shape kind {kind!r}: expected a box, capsule or sphere")


def _patch_characters(scene: newton.ModelBuilder, per_character: list[tuple]):
    """Rewrites replicated nominal characters to their own morphologies (builder lists, before finalize)."""
    from .humanoid import body_parent_index

    nb, nq = CrowdModel.body_count, CrowdModel.qd_count
    parents = body_parent_index()
    identity = wp.quat_identity()
    for c, (layout, _kp, kd, mass_props) in enumerate(per_character):
        b0 = c * nb
        for b in range(nb):
            i = b0 + b
            shape = layout.shapes[b]
            m, com, inertia, kind = mass_props[b]
            scene.shape_scale[i] = wp.vec3(*shape.size)
            scene.shape_transform[i] = wp.transform(wp.vec3(*shape.center), identity)
            scene.shape_collision_radius[i] = shape_bounding_radius(kind, shape.size)
            scene.body_mass[i] = m
            scene.body_inv_mass[i] = 1.0 / m
            scene.body_com[i] = wp.vec3(*com)
            scene.body_inertia[i] = inertia
            scene.body_inv_inertia[i] = wp.inverse(inertia)
            scene.body_q[i] = wp.transform(wp.vec3(*layout.body_origin[b]), identity)
            if parents[b] >= 0:
                offset = layout.body_origin[b] - layout.body_origin[parents[b]]
                scene.joint_X_p[i] = wp.transform(wp.vec3(*offset), identity)
        d0 = c * nq + 6
        for k in range(CrowdModel.dof_count):
            scene.joint_target_kd[d0 + k] = float(kd[k])
            scene.joint_effort_limit[d0 + k] = float(layout.dof_torque_limit[k])


def _check_count(count: int):
    if not isinstance(count, int) or count < 1:
        raise ValueError(f"character count must be a positive integer, got {count!r}")


def _check_time(time: float, duration: float):
    if not (math.isfinite(time) and time >= 0.0):
        raise ValueError(f"event time must be >= 0 s, got {time}")
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"event duration must be > 0 s, got {duration}")


def _quat_about_z(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * angle), math.cos(0.5 * angle))


_LYING = ("prone", "supine", "side")


def _lying_quat(lying: str, heading: float) -> np.ndarray:
    """Root orientation lying on the ground with the head toward ``heading``: body axes (X belly, Y left,
    Z head) as columns in world coordinates."""
    h = np.array([math.cos(heading), math.sin(heading), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    Z = h
    X = {"prone": -z, "supine": z, "side": np.cross(h, z)}[lying]
    Y = np.cross(Z, X)
    return _matrix_quat(np.stack([X, Y, Z], axis=1))


def _matrix_quat(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) quaternion of a rotation matrix."""
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2.0, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2.0, R[0, 2] - R[2, 0])
    zq = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2.0, R[1, 0] - R[0, 1])
    return np.array([x, y, zq, w])


def _quat_mul(a, b) -> np.ndarray:
    """Hamilton product of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def _random_quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)
