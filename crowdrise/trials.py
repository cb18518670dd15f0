"""Rise trials: fallen characters made by real perturbations, each to be left to pick itself up.

A trial is one character in its own world, body height 0.8–1.2× and mass 0.7–1.4× of nominal (girth and the
arms' and legs' length scales drawn from ranges, 1.0 by default), knocked down by one of: a push from a random
direction, a trip (the foot pulled back under a forward push), a radial blast, a drop from a random orientation,
or lying prone, supine or on its side. ``benchmarks/rise_success.py`` measures them and ``crowdrise tune``
searches the rise parameters on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .humanoid import Morphology

__all__ = ["KINDS", "PROPORTIONS", "SCENE_SPANS", "Trial", "add_trial", "crouch_pose", "draw_trials"]

KINDS = ("push", "trip", "blast", "drop", "prone", "supine", "side")
"""How a fallen trial is knocked down (cycled through in this order)."""

NOMINAL = Morphology()

PROPORTIONS = (
    ("girth", "girth_scale", "limb and trunk thickness scale", "0.85,1.25"),
    ("arm_scale", "arm_scale", "arm length scale", "0.95,1.05"),
    ("leg_scale", "leg_scale", "leg length scale", "0.95,1.05"),
)
"""Body proportions a trial may draw: record key, the Morphology field, what it scales, and the range the scenes
draw. Each has a random stream of its own (the table's order numbers them), so its default (1.0) leaves every
other draw, and so every trial, as it was."""

SCENE_SPANS = {key: tuple(float(x) for x in scenes.split(",")) for key, _f, _w, scenes in PROPORTIONS}
"""The ranges the packaged scenes draw the proportions from."""


@dataclass
class Trial:
    """One drawn trial: its body, how it is knocked down, and what the record of it starts with."""

    kind: str
    morphology: Morphology
    heading: float
    direction: float = 0.0
    """Direction of a push, trip or blast [rad]."""
    drop_height: float = 0.0
    pose: dict = field(default_factory=dict)
    record: dict = field(default_factory=dict)


def crouch_pose(rng: np.random.Generator) -> dict[str, float]:
    """A random crouch or forward fold with the hands reaching to the ground [rad] (the rise's phase 1 start
    that ``--start phase1`` measures and the scenes' ``crouched_fraction`` spawns)."""
    hip = float(rng.uniform(1.6, 2.05))
    knee = hip - float(rng.uniform(0.2, 0.6))
    shoulder = float(rng.uniform(1.2, 1.6))
    pose = {"ankle_flex_l": 0.43, "ankle_flex_r": 0.43, "lumbar_flex": 0.35, "thorax_flex": 0.3}
    pose.update(hip_flex_l=hip, hip_flex_r=hip, knee_l=knee, knee_r=knee)
    pose.update(shoulder_flex_l=shoulder, shoulder_flex_r=shoulder)
    return pose


def draw_trials(count: int, seed: int, start: str = "fallen", spans: dict | None = None) -> list[Trial]:
    """Draws ``count`` trials. ``start``: ``"fallen"`` (the whole rise), ``"crouch"`` (phase 2 alone) or
    ``"phase1"`` (hands-down crouches and folds); ``spans``: key of :data:`PROPORTIONS` → (lo, hi)."""
    spans = {key: (1.0, 1.0) for key, *_ in PROPORTIONS} | dict(spans or {})
    rng = np.random.default_rng(seed)
    streams = {key: np.random.default_rng([seed, j + 1]) for j, (key, *_) in enumerate(PROPORTIONS)}
    trials = []
    for i in range(count):
        height = NOMINAL.height * rng.uniform(0.8, 1.2)
        mass = NOMINAL.mass * rng.uniform(0.7, 1.4)
        scales = {key: float(streams[key].uniform(lo, hi)) if hi > lo else float(lo) for key, (lo, hi) in spans.items()}
        morph = Morphology(height=height, mass=mass, **{fld: scales[key] for key, fld, *_ in PROPORTIONS})
        heading = rng.uniform(-math.pi, math.pi)
        kind = start if start in ("crouch", "phase1") else KINDS[i % len(KINDS)]
        rec = {"trial": i, "kind": kind, "height_m": round(height, 4), "mass_kg": round(mass, 3)}
        rec.update({key: round(v, 4) for key, v in scales.items()})
        trial = Trial(kind, morph, heading, record=rec)
        if kind == "crouch":
            hip = rng.uniform(1.75, 2.0)
            knee = hip - rng.uniform(0.25, 0.35)
            pose = {"ankle_flex_l": 0.43, "ankle_flex_r": 0.43, "shoulder_flex_l": 1.5, "shoulder_flex_r": 1.5}
            pose.update(hip_flex_l=hip, hip_flex_r=hip, knee_l=knee, knee_r=knee)
            trial.pose = pose
            rec.update(hip_flex=round(hip, 3), knee=round(knee, 3))
        elif kind == "phase1":
            pose = crouch_pose(rng)
            trial.pose = pose
            rec.update(
                hip_flex=round(pose["hip_flex_l"], 3),
                knee=round(pose["knee_l"], 3),
                shoulder_flex=round(pose["shoulder_flex_l"], 3),
            )
        elif kind == "drop":
            trial.drop_height = float(rng.uniform(0.1, 0.6))
        elif kind in ("push", "trip", "blast"):
            trial.direction = float(rng.uniform(-math.pi, math.pi))
            rec["direction_rad"] = round(trial.direction, 4)
        trials.append(trial)
    return trials


def add_trial(builder, trial: Trial, position: tuple[float, float], seed: int, rise_params=None) -> int:
    """Adds ``trial``'s character (and its perturbation) at ``position`` to a :class:`~crowdrise.CrowdBuilder`
    whose worlds are separate; ``seed`` seeds a dropped pose. Returns the character's index."""
    kind, morph = trial.kind, trial.morphology
    kw = {"position": position, "heading": trial.heading, "rise_params": rise_params}
    if kind == "crouch":
        return builder.add_character(morph, pose=trial.pose, start_phase="lifting", **kw)
    if kind == "phase1":
        return builder.add_character(morph, pose=trial.pose, start_phase="crawling", **kw)
    if kind in ("prone", "supine", "side"):
        return builder.add_character(morph, drop_height=0.05, lying=kind, seed=seed, **kw)
    if kind == "drop":
        return builder.add_character(morph, drop_height=trial.drop_height, seed=seed, **kw)
    c = builder.add_character(morph, **kw)
    d = np.array([math.cos(trial.direction), math.sin(trial.direction), 0.0])
    scale = morph.mass / NOMINAL.mass
    if kind == "push":
        builder.add_push(time=0.5, force=tuple(500.0 * scale * d), duration=0.2, character=c, body="chest")
    elif kind == "trip":
        builder.add_push(time=0.5, force=tuple(-400.0 * scale * d), duration=0.1, character=c, body="foot_l")
        builder.add_push(time=0.5, force=tuple(300.0 * scale * d), duration=0.2, character=c, body="chest")
    else:
        center = (position[0] - 0.8 * d[0], position[1] - 0.8 * d[1], 0.3)
        builder.add_blast(center=center, time=0.5, magnitude=60.0 * scale, radius=1.5, duration=0.15)
    return c
