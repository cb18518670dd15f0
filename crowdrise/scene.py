"""Scene files: TOML descriptions of a crowd, its physics and its perturbations, validated into frozen dataclasses.

A scene is loaded with :func:`load_scene` (a path, or the bare name of a packaged scene such as ``"plaza"``) and
turned into a :class:`~crowdrise.model.CrowdModel` with :func:`build_scene`. Every validation problem raises
:class:`SceneError` with one message naming the file, the key path, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .config import SOLVERS, DetectionConfig, DriveConfig, PhysicsConfig, RiseStyle
from .humanoid import BODY_NAMES, Morphology
from .trials import crouch_pose

__all__ = [
    "CharactersConfig",
    "EventConfig",
    "OutputConfig",
    "Scene",
    "SceneError",
    "build_scene",
    "load_scene",
    "scene_names",
]

LAYOUTS = ("grid", "disc", "ring")
EVENT_KINDS = ("push", "blast", "trip")
USD_LAYOUTS = ("skel", "rigid")
TRIP_BODIES = ("shin_l", "shin_r", "foot_l", "foot_r")
MAX_CHARACTERS = 100_000


class SceneError(ValueError):
    """A scene file is missing, malformed or holds an invalid value (one message naming file, key and value)."""


@dataclass(frozen=True)
class CharactersConfig:
    """Who is in the crowd and where they stand."""

    count: int = 16
    """Number of characters. 1–100000."""
    layout: str = "grid"
    """Placement: ``"grid"`` (square grid, ``spacing`` apart, all facing +X), ``"disc"`` (random positions in a
    disc of ``radius``, at least ``min_distance`` apart, random headings) or ``"ring"`` (evenly on a circle of
    ``radius``, facing the centre)."""
    spacing: float = 1.5
    """Grid spacing [m] (grid layout; also sets the ring radius when ``radius`` is not given). 0.3–100."""
    radius: float | None = None
    """Disc / ring radius [m]; not given: sized from the count (and ``min_distance`` / ``spacing``). 0.1–10000."""
    min_distance: float = 1.0
    """Smallest distance between two characters in the disc layout [m]. 0.3–100."""
    height: tuple[float, float] = (1.75, 1.75)
    """Standing height range ``[min, max]`` [m], drawn uniformly per character. Within 0.5–2.5."""
    mass: tuple[float, float] = (70.0, 70.0)
    """Body mass range ``[min, max]`` [kg]. Within 10–250."""
    girth: tuple[float, float] = (1.0, 1.0)
    """Girth scale range (limb radii, trunk width; heavy bodies are wider). Within 0.6–1.8."""
    arm_scale: tuple[float, float] = (1.0, 1.0)
    """Arm length scale range. Within 0.7–1.4."""
    leg_scale: tuple[float, float] = (1.0, 1.0)
    """Leg length scale range (the trunk shrinks to keep the height). Within 0.7–1.4."""
    strength: tuple[float, float] = (1.0, 1.0)
    """Torque-limit scale range. Within 0.3–3."""
    fallen_fraction: float = 0.0
    """Share of the characters spawned dropped in random orientations and poses, so they start on the ground in
    a random fallen configuration. 0–1."""
    drop_height: float = 0.3
    """Clearance of the lowest point of a dropped character above the ground at spawn [m]. 0.02–10."""
    rise: bool = True
    """The rise controller: characters that come to rest on the ground try to get back up with their own joint
    torques (Kenwright's phases 0-2); ``false`` leaves the fallen lying. Not every attempt succeeds; a run's
    closing summary counts those who stood back up."""
    crouched_fraction: float = 0.0
    """Share of the characters spawned crouched or folded forward with their hands reaching to the ground, in
    the rise's phase 1 (needs ``rise = true``). 0–1; with ``fallen_fraction`` at most 1 in total."""
    rise_params: str = "tuned"
    """The rise controller's parameters: ``"tuned"`` (the set the package ships), ``"untuned"`` (the parameter
    table's defaults) or a parameter file written by ``crowdrise tune`` (a path relative to the scene file)."""


@dataclass(frozen=True)
class EventConfig:
    """One perturbation."""

    kind: str
    """``"push"`` (a force on one body), ``"blast"`` (radial force from a point on every body in range) or
    ``"trip"`` (a short strong horizontal push on a shin or foot, sweeping the feet)."""
    time: float
    """Start time [s]; within the scene duration."""
    duration: float = 0.1
    """How long the force acts [s] (trip default 0.06). 0.001–10."""
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Push / trip: world-frame force [N] (a trip uses only its horizontal part)."""
    center: tuple[float, float, float] = (0.0, 0.0, 0.5)
    """Blast: centre [m]."""
    magnitude: float = 0.0
    """Blast: peak acceleration at the centre [N/kg], falling off linearly to zero at ``radius``. 0–10000."""
    radius: float = 1.0
    """Blast: reach [m]. 0.01–10000."""
    character: int = -1
    """Push / trip: target character index, -1 for all."""
    body: str = "chest"
    """Push: body name (one of :data:`crowdrise.humanoid.BODY_NAMES`); trip: ``shin_l``, ``shin_r``, ``foot_l``
    or ``foot_r`` (default ``shin_l``)."""


@dataclass(frozen=True)
class OutputConfig:
    """What a run writes."""

    usd: bool = True
    """Write ``crowd.usd`` (animated USD stage)."""
    usd_layout: str = "skel"
    """USD layout: ``"skel"`` (UsdSkel skeletons with bound meshes) or ``"rigid"`` (one Xform per body)."""
    preview: bool = True
    """Render the off-screen preview (PNG key frames and, if enabled, MP4 / GIF)."""
    png_every: float = 5.0
    """Preview PNG key frame interval [s of simulation]; 0 disables key frames (the final frame is always
    written). 0–3600."""
    video: bool = True
    """Write ``preview.mp4``."""
    gif: bool = False
    """Write ``preview.gif``."""
    preview_fps: float = 10.0
    """Rate the preview samples frames at, and the rate the MP4 and GIF play at (real speed); rounded to a whole
    number of simulation frames (10 and 20 also keep the GIF's 1/100 s frame times exact). 1–60."""
    preview_size: tuple[int, int] = (1280, 720)
    """Preview image ``[width, height]`` [pixels] of the MP4 and PNGs, side panel included. 160–3840 × 120–2160."""
    gif_scale: int = 2
    """The GIF's frames are the preview image shrunk by this whole factor (its side panel is drawn at the smaller
    size, at least 200 pixels wide so the text stays readable). 1–8."""
    metrics: bool = True
    """Write ``metrics.json`` / ``metrics.csv`` and the summary plots."""


@dataclass(frozen=True)
class Scene:
    """A validated scene file."""

    name: str
    """Scene name (default: the file name without ``.toml``)."""
    description: str = ""
    """One-line description shown by ``crowdrise scenes``."""
    seed: int = 0
    """Seed of morphology draws, placement and drop poses. >= 0."""
    duration: float = 8.0
    """Simulated time [s]. 0.01–3600."""
    characters: CharactersConfig = field(default_factory=CharactersConfig)
    """The crowd (``[characters]`` table)."""
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    """Stepping (``[physics]`` table)."""
    drive: DriveConfig = field(default_factory=DriveConfig)
    """Servo tuning (optional ``[drive]`` table)."""
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    """Fall / rest detection thresholds (optional ``[detection]`` table)."""
    events: tuple[EventConfig, ...] = ()
    """Perturbations (``[[events]]`` array of tables)."""
    style: RiseStyle = field(default_factory=RiseStyle)
    """Rise style (optional ``[style]`` table, :class:`crowdrise.config.RiseStyle`); used by the rise controller."""
    output: OutputConfig = field(default_factory=OutputConfig)
    """Outputs (optional ``[output]`` table)."""
    path: str = ""
    """File the scene was loaded from."""


# ----------------------------------------------------------------------------------------------- validation
_PHYSICS_RANGES = {
    "fps": (10.0, 240.0),
    "substeps": (1, 64),
    "iterations": (1, 32),
    "friction": (0.2, 3.0),
    "gravity": (-100.0, 100.0),
    "rigid_contact_max": (0, 100_000_000),
}
_DRIVE_RANGES = {
    "stiffness_hz": (0.2, 20.0),
    "damping_ratio": (0.0, 4.0),
    "falling_tone": (0.0, 1.0),
    "resting_tone": (0.0, 1.0),
    "balance_gain": (0.0, 20.0),
    "balance_damping": (0.0, 10.0),
    "target_rate": (0.5, 20.0),
}
_DETECTION_RANGES = {
    "fall_tilt_deg": (10.0, 90.0),
    "fall_com_margin": (0.0, 1.0),
    "rest_linear_speed": (0.001, 10.0),
    "rest_angular_speed": (0.001, 50.0),
    "rest_window": (0.0, 10.0),
    "unstable_speed": (1.0, 1000.0),
}
_STYLE_RANGES = {  # the ranges documented on crowdrise.config.RiseStyle
    "rise_speed": (0.05, 1.5),
    "com_height": (0.6, 1.3),
    "leg_extension": (0.8, 1.0),
    "arm_extension": (0.7, 1.0),
    "swing_height": (0.02, 0.4),
    "sway": (0.0, 0.2),
    "look_around": (0.0, 0.8),
    "knee_swivel": (-0.6, 0.6),
    "elbow_swivel": (-0.8, 0.8),
    "tired": (0.0, 1.0),
}
_OUTPUT_RANGES = {
    "png_every": (0.0, 3600.0),
    "preview_fps": (1.0, 60.0),
    "preview_size": ((160, 3840), (120, 2160)),
    "gif_scale": (1, 8),
}
_MORPH_KEYS = {  # characters.<key> -> Morphology field
    "height": "height",
    "mass": "mass",
    "girth": "girth_scale",
    "arm_scale": "arm_scale",
    "leg_scale": "leg_scale",
    "strength": "strength",
}


def _fmt(value: Any) -> str:
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return repr(value)


def _num_str(x: float) -> str:
    return f"{x:g}"


def _is_finite_number(x: Any) -> bool:
    """A real number (not a bool) representable as a finite float (huge TOML integers are not)."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # an int too large for a float
        return False


class _Table:
    """Reads one TOML table, tracking which keys were used so unknown keys can be reported."""

    def __init__(self, file: str, data: Any, path: str):
        self.file = file
        self.path = path
        if not isinstance(data, dict):
            raise SceneError(f"{file}: {path} = {_fmt(data)}: expected a table")
        self.data = data
        self.used: set[str] = set()

    def key(self, k: str) -> str:
        return f"{self.path}.{k}" if self.path else k

    def fail(self, k: str, value: Any, allowed: str):
        raise SceneError(f"{self.file}: {self.key(k)} = {_fmt(value)}: {allowed}")

    def has(self, k: str) -> bool:
        return k in self.data

    def raw(self, k: str, default: Any = None) -> Any:
        self.used.add(k)
        return self.data.get(k, default)

    def number(self, k: str, default, lo=None, hi=None, *, integer: bool = False, even: bool = False):
        if k not in self.data:
            return default
        v = self.raw(k)
        kind = "an integer" if integer else "a number"
        if isinstance(v, bool) or not isinstance(v, int | float) or (integer and not isinstance(v, int)):
            self.fail(k, v, f"expected {kind}" + _range_text(lo, hi))
        if not integer and not _is_finite_number(v):
            self.fail(k, v, "expected a finite number" + _range_text(lo, hi))
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.fail(k, v, f"expected {kind}" + _range_text(lo, hi))
        if even and v % 2:
            self.fail(k, v, f"must be even (the simulator double-buffers its substeps){_range_text(lo, hi)}")
        return int(v) if integer else float(v)

    def boolean(self, k: str, default: bool) -> bool:
        if k not in self.data:
            return default
        v = self.raw(k)
        if not isinstance(v, bool):
            self.fail(k, v, "expected true or false")
        return v

    def string(self, k: str, default: str | None, choices=None) -> str:
        if k not in self.data:
            return default
        v = self.raw(k)
        if not isinstance(v, str):
            self.fail(k, v, "expected a string" + (f" (one of {', '.join(choices)})" if choices else ""))
        if choices is not None and v not in choices:
            self.fail(k, v, f"allowed: {', '.join(choices)}")
        return v

    def range_pair(self, k: str, default: tuple[float, float], lo: float, hi: float) -> tuple[float, float]:
        """``[min, max]`` within [lo, hi]; a single number means a fixed value."""
        if k not in self.data:
            return default
        v = self.raw(k)
        allowed = f"expected [min, max] (or one number) within {_num_str(lo)}–{_num_str(hi)}"
        vals = v if isinstance(v, list) else [v, v]
        if len(vals) != 2 or not all(_is_finite_number(x) for x in vals):
            self.fail(k, v, allowed)
        a, b = float(vals[0]), float(vals[1])
        if not (math.isfinite(a) and math.isfinite(b) and lo <= a <= hi and lo <= b <= hi):
            self.fail(k, v, allowed)
        if a > b:
            self.fail(k, v, f"min must not exceed max; {allowed}")
        return (a, b)

    def int_pair(self, k: str, default: tuple[int, int], first: tuple[int, int], second: tuple[int, int]):
        """``[a, b]`` of integers, ``a`` within ``first`` and ``b`` within ``second``."""
        if k not in self.data:
            return default
        v = self.raw(k)
        allowed = (
            f"expected [{_num_str(first[0])}–{_num_str(first[1])}, {_num_str(second[0])}–{_num_str(second[1])}] "
            "(two integers)"
        )
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) and not isinstance(x, bool) for x in v)):
            self.fail(k, v, allowed)
        if not (first[0] <= v[0] <= first[1] and second[0] <= v[1] <= second[1]):
            self.fail(k, v, allowed)
        return (int(v[0]), int(v[1]))

    def vector(self, k: str, default: tuple, n: int, *, allow_2d: bool = False) -> tuple[float, ...]:
        if k not in self.data:
            return default
        v = self.raw(k)
        sizes = (2, n) if allow_2d else (n,)
        ok = isinstance(v, list) and len(v) in sizes
        ok = ok and all(_is_finite_number(x) for x in v)
        if not ok:
            self.fail(k, v, f"expected a list of {' or '.join(map(str, sizes))} numbers")
        vals = [float(x) for x in v] + [0.0] * (n - len(v))
        return tuple(vals)

    def table(self, k: str) -> _Table:
        return _Table(self.file, self.raw(k, {}), self.key(k))

    def done(self):
        unknown = [k for k in self.data if k not in self.used]
        if unknown:
            k = unknown[0]
            allowed = ", ".join(sorted(self.used | set(self._known))) if self._known else ""
            self.fail(k, self.data[k], f"unknown key; allowed keys: {allowed}")

    _known: tuple[str, ...] = ()

    def known(self, *keys: str) -> _Table:
        self._known = keys
        return self


def _range_text(lo, hi) -> str:
    if lo is not None and hi is not None:
        return f" within {_num_str(lo)}–{_num_str(hi)}"
    if lo is not None:
        return f" >= {_num_str(lo)}"
    if hi is not None:
        return f" <= {_num_str(hi)}"
    return ""


def _config(t: _Table, cls, ranges: dict, choices: dict | None = None, even: tuple = ()):
    """Reads a frozen config dataclass (PhysicsConfig, DriveConfig, ...) field by field from its defaults' types."""
    choices = choices or {}
    values = {}
    names = [f.name for f in dataclasses.fields(cls)]
    t.known(*names)
    for f in dataclasses.fields(cls):
        default = f.default
        if f.name in choices:
            values[f.name] = t.string(f.name, default, choices[f.name])
        elif isinstance(default, bool):
            values[f.name] = t.boolean(f.name, default)
        elif isinstance(default, int):
            lo, hi = ranges.get(f.name, (None, None))
            values[f.name] = t.number(f.name, default, lo, hi, integer=True, even=f.name in even)
        elif isinstance(default, float):
            lo, hi = ranges.get(f.name, (None, None))
            values[f.name] = t.number(f.name, default, lo, hi)
        elif isinstance(default, str):
            values[f.name] = t.string(f.name, default)
        elif isinstance(default, tuple):
            values[f.name] = t.int_pair(f.name, default, *ranges[f.name])
    t.done()
    return cls(**values)


def _rise_params_key(t: _Table, default: str) -> str:
    """``characters.rise_params``: a name, or a parameter file (resolved next to the scene file and loaded here,
    so a bad file fails before any simulation)."""
    from .rise_params import load_rise_params

    value = t.string("rise_params", default)
    if value in ("tuned", "untuned"):
        return value
    base = os.path.dirname(os.path.abspath(t.file)) if t.file and not t.file.startswith("<") else os.getcwd()
    path = value if os.path.isabs(value) else os.path.join(base, value)
    try:
        load_rise_params(path)
    except ValueError as e:
        t.fail("rise_params", value, f'"tuned", "untuned" or a readable parameter file ({e})')
    return path


def _characters(t: _Table) -> CharactersConfig:
    d = CharactersConfig()
    keys = [f.name for f in dataclasses.fields(CharactersConfig)]
    t.known(*keys)
    morph = {}
    for key, mfield in _MORPH_KEYS.items():
        lo, hi = Morphology.RANGES[mfield]
        morph[key] = t.range_pair(key, getattr(d, key), lo, hi)
    cfg = CharactersConfig(
        count=t.number("count", d.count, 1, MAX_CHARACTERS, integer=True),
        layout=t.string("layout", d.layout, LAYOUTS),
        spacing=t.number("spacing", d.spacing, 0.3, 100.0),
        radius=t.number("radius", d.radius, 0.1, 10_000.0),
        min_distance=t.number("min_distance", d.min_distance, 0.3, 100.0),
        fallen_fraction=t.number("fallen_fraction", d.fallen_fraction, 0.0, 1.0),
        drop_height=t.number("drop_height", d.drop_height, 0.02, 10.0),
        rise=t.boolean("rise", d.rise),
        crouched_fraction=t.number("crouched_fraction", d.crouched_fraction, 0.0, 1.0),
        rise_params=_rise_params_key(t, d.rise_params),
        **morph,
    )
    if cfg.crouched_fraction > 0.0 and not cfg.rise:
        t.fail("crouched_fraction", cfg.crouched_fraction, "0 unless rise = true (crouched spawns start rising)")
    if cfg.crouched_fraction + cfg.fallen_fraction > 1.0 + 1e-9:
        t.fail(
            "crouched_fraction",
            cfg.crouched_fraction,
            f"at most 1 - fallen_fraction = {1.0 - cfg.fallen_fraction:g} (each character is one or the other)",
        )
    if cfg.layout == "disc" and cfg.radius is not None and cfg.count * cfg.min_distance**2 > 1.5 * cfg.radius**2:
        t.fail(
            "radius",
            cfg.radius,
            f"{cfg.count} characters {cfg.min_distance:g} m apart need a disc radius >= "
            f"{math.sqrt(cfg.count * cfg.min_distance**2 / 1.5):.2f} m",
        )
    t.done()
    return cfg


def _event(t: _Table, duration: float, count: int) -> EventConfig:
    t.known(*[f.name for f in dataclasses.fields(EventConfig)])
    if not t.has("kind"):
        t.fail("kind", "(missing)", f"every event needs a kind: {', '.join(EVENT_KINDS)}")
    kind = t.string("kind", None, EVENT_KINDS)
    if not t.has("time"):
        raise SceneError(f"{t.file}: {t.key('time')} is missing: every event needs a start time [s]")
    time = t.number("time", 0.0, 0.0)
    if time > duration:
        t.fail("time", time, f"past the end of the scene (duration = {duration:g} s)")
    dur = t.number("duration", 0.06 if kind == "trip" else 0.1, 0.001, 10.0)
    ev = {"kind": kind, "time": time, "duration": dur}
    if kind == "blast":
        ev["center"] = t.vector("center", EventConfig.center, 3)
        ev["magnitude"] = t.number("magnitude", 0.0, 0.0, 10_000.0)
        ev["radius"] = t.number("radius", 1.0, 0.01, 10_000.0)
    else:
        ev["force"] = t.vector("force", (0.0, 0.0, 0.0), 3, allow_2d=kind == "trip")
        ev["character"] = t.number("character", -1, -1, count - 1, integer=True)
        bodies = TRIP_BODIES if kind == "trip" else BODY_NAMES
        ev["body"] = t.string("body", "shin_l" if kind == "trip" else "chest", bodies)
        if kind == "trip":
            fx, fy, _ = ev["force"]
            ev["force"] = (fx, fy, 0.0)
    for k in t.data:  # keys of another kind (e.g. magnitude on a push) are errors, not silently ignored
        if k not in t.used and k in t._known:
            t.fail(k, t.data[k], f"not used by a {kind} event")
    t.done()
    return EventConfig(**ev)


def parse_scene(data: dict, file: str = "<scene>", default_name: str = "scene") -> Scene:
    """Validates a parsed TOML document into a :class:`Scene`."""
    top = _Table(file, data, "")
    top.known(
        "name",
        "description",
        "seed",
        "duration",
        "characters",
        "physics",
        "drive",
        "detection",
        "events",
        "style",
        "output",
    )
    name = top.string("name", default_name)
    description = top.string("description", "")
    seed = top.number("seed", 0, 0, 2**63 - 1, integer=True)
    duration = top.number("duration", 8.0, 0.01, 3600.0)
    characters = _characters(top.table("characters"))
    physics = _config(top.table("physics"), PhysicsConfig, _PHYSICS_RANGES, {"solver": SOLVERS}, even=("substeps",))
    drive = _config(top.table("drive"), DriveConfig, _DRIVE_RANGES)
    detection = _config(top.table("detection"), DetectionConfig, _DETECTION_RANGES)
    style = _config(top.table("style"), RiseStyle, _STYLE_RANGES)
    output = _config(top.table("output"), OutputConfig, _OUTPUT_RANGES, {"usd_layout": USD_LAYOUTS})
    raw_events = top.raw("events", [])
    if not isinstance(raw_events, list):
        top.fail("events", raw_events, "expected an array of tables ([[events]])")
    events = tuple(
        _event(_Table(file, e, f"events[{i}]"), duration, characters.count) for i, e in enumerate(raw_events)
    )
    top.done()
    return Scene(
        name=name,
        description=description,
        seed=seed,
        duration=duration,
        characters=characters,
        physics=physics,
        drive=drive,
        detection=detection,
        events=events,
        style=style,
        output=output,
        path=file,
    )


# ----------------------------------------------------------------------------------------------- loading
def _packaged():
    return resources.files("crowdrise.scenes")


def scene_names() -> list[str]:
    """Names of the scenes shipped with crowdrise (``crowdrise/scenes/*.toml``)."""
    return sorted(p.name[: -len(".toml")] for p in _packaged().iterdir() if p.name.endswith(".toml"))


def load_scene(path_or_name: str | os.PathLike) -> Scene:
    """Loads and validates a scene file, or a packaged scene by bare name (``"plaza"``)."""
    s = os.fspath(path_or_name)
    p = Path(s)
    is_name = not (p.suffix == ".toml" or os.sep in s or "/" in s or p.exists())
    if is_name:
        res = _packaged() / f"{s}.toml"
        if not res.is_file():
            raise SceneError(
                f"no scene file {s!r} and no packaged scene named {s!r}; packaged scenes: {', '.join(scene_names())}"
            )
        text, file, stem = res.read_text(encoding="utf-8"), f"{s}.toml (packaged)", s
    else:
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise SceneError(f"{s}: scene file not found") from None
        except (OSError, UnicodeDecodeError) as e:
            raise SceneError(f"{s}: cannot read scene file: {e}") from None
        file, stem = s, p.stem
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{file}: invalid TOML: {e}") from None
    except ValueError as e:  # e.g. an integer with more digits than Python converts from a string
        raise SceneError(f"{file}: invalid TOML: {e}") from None
    except RecursionError:
        raise SceneError(f"{file}: invalid TOML: arrays or tables nested too deeply") from None
    return parse_scene(data, file, stem)


# ----------------------------------------------------------------------------------------------- building
def _positions(ch: CharactersConfig, count: int, rng: np.random.Generator, radius_fits: bool):
    """(x, y, heading) per character for the scene's layout."""
    if ch.layout == "grid":
        cols = max(1, math.ceil(math.sqrt(count)))
        rows = math.ceil(count / cols)
        out = []
        for i in range(count):
            r, c = divmod(i, cols)
            out.append(((c - 0.5 * (cols - 1)) * ch.spacing, (r - 0.5 * (rows - 1)) * ch.spacing, 0.0))
        return out
    if ch.layout == "ring":
        radius = ch.radius if ch.radius is not None else max(1.0, count * ch.spacing / (2 * math.pi))
        out = []
        for i in range(count):
            a = 2 * math.pi * i / count
            out.append((radius * math.cos(a), radius * math.sin(a), a + math.pi))  # facing the centre
        return out
    need = math.sqrt(count * ch.min_distance**2 / 1.2)
    radius = need if ch.radius is None else (ch.radius if radius_fits else max(ch.radius, need))
    from .builder import sample_disc

    try:
        pts = sample_disc(rng, count, radius, ch.min_distance)
    except ValueError as e:
        raise SceneError(str(e)) from None
    return [(float(p[0]), float(p[1]), float(rng.uniform(-math.pi, math.pi))) for p in pts]


def build_scene(
    scene: Scene,
    *,
    device: str | None = None,
    characters: int | None = None,
    seed: int | None = None,
    solver: str | None = None,
):
    """Builds the :class:`~crowdrise.model.CrowdModel` of a scene.

    Args:
        scene: A validated scene.
        device: Warp device (``"cpu"``, ``"cuda"``, ...).
        characters: Override of ``characters.count`` (a disc grows to fit; events aimed at characters beyond the
            new count are dropped).
        seed: Override of the scene seed.
        solver: Override of ``physics.solver``.
    """
    from .builder import CrowdBuilder

    ch = scene.characters
    count = ch.count if characters is None else int(characters)
    if isinstance(characters, bool) or not 1 <= count <= MAX_CHARACTERS:
        raise SceneError(f"characters = {characters!r}: expected an integer within 1–{MAX_CHARACTERS}")
    seed = scene.seed if seed is None else int(seed)
    physics = scene.physics
    if solver is not None:
        if solver not in SOLVERS:
            raise SceneError(f"solver = {solver!r}: allowed: {', '.join(SOLVERS)}")
        physics = dataclasses.replace(physics, solver=solver)
    rng = np.random.default_rng(seed)
    builder = CrowdBuilder(
        physics,
        scene.drive,
        scene.detection,
        scene.style,
        seed=int(rng.integers(2**31)),
        rise=ch.rise,
        rise_params=ch.rise_params,
    )

    draws = {k: rng.uniform(*getattr(ch, k), size=count) for k in _MORPH_KEYS}
    morphs = [Morphology(**{_MORPH_KEYS[k]: float(v[i]) for k, v in draws.items()}) for i in range(count)]
    n_drop = round(ch.fallen_fraction * count)
    dropped = set(rng.choice(count, size=n_drop, replace=False).tolist()) if n_drop else set()
    n_crouch = min(count - n_drop, round(ch.crouched_fraction * count))
    crouched = set()
    if n_crouch:  # drawn only when asked for, so scenes without it keep their random streams
        rest = np.array(sorted(set(range(count)) - dropped))
        crouched = set(rng.choice(rest, size=n_crouch, replace=False).tolist())
    placements = _positions(ch, count, rng, radius_fits=characters is None)
    for i, (x, y, heading) in enumerate(placements):
        if i in crouched:
            builder.add_character(
                morphs[i], position=(x, y), heading=heading, pose=crouch_pose(rng), start_phase="crawling"
            )
            continue
        builder.add_character(
            morphs[i], position=(x, y), heading=heading, drop_height=ch.drop_height if i in dropped else None
        )
    for ev in events_for(scene, count):
        if ev.kind == "blast":
            builder.add_blast(
                center=ev.center, time=ev.time, magnitude=ev.magnitude, radius=ev.radius, duration=ev.duration
            )
        else:  # push, and trip = a short strong horizontal push on a shin / foot
            builder.add_push(time=ev.time, force=ev.force, duration=ev.duration, character=ev.character, body=ev.body)
    return builder.finalize(device)


def events_for(scene: Scene, count: int) -> list[EventConfig]:
    """The scene's events that apply to a crowd of ``count`` characters."""
    return [e for e in scene.events if e.kind == "blast" or e.character < count]
