"""Shared fixtures: a lightweight stand-in for a CrowdModel and synthetic recorded poses (no simulation)."""

from types import SimpleNamespace

import numpy as np
import pytest

from crowdrise.humanoid import Morphology, character_layout
from crowdrise.recorder import rest_body_q


def make_fake_model(n: int = 3, fps: float = 30.0):
    """Just what the exporters read from a CrowdModel: counts, morphologies, layouts, fps, device."""
    morphs = [Morphology(height=1.5 + 0.1 * (c % 5), mass=60.0 + 5.0 * (c % 4)) for c in range(n)]
    return SimpleNamespace(
        character_count=n,
        morphologies=morphs,
        layouts=[character_layout(m) for m in morphs],
        physics_config=SimpleNamespace(fps=fps),
        device="cpu",
    )


def random_quat(rng, shape, max_angle=0.6):
    axis = rng.normal(size=(*shape, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = rng.uniform(-max_angle, max_angle, size=(*shape, 1))
    return np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=-1)


def make_synthetic_recording(model, frames: int = 30, seed: int = 0, still: dict | None = None):
    """Rest pose + random per-body rotations and jitter each frame (joints drift like a ragdoll's).

    ``still`` maps a character to a (start, stop) frame window during which it does not move.
    """
    rng = np.random.default_rng(seed)
    n = model.character_count
    q = np.repeat(rest_body_q(model)[None], frames, axis=0).astype(np.float64)
    q[..., 3:7] = random_quat(rng, (frames, n, 14))
    q[..., 0:3] += rng.normal(scale=0.05, size=(frames, n, 14, 3))
    q[..., 0:2] += np.linspace(0.0, 1.0, frames)[:, None, None, None]  # the crowd drifts along +X/+Y
    for c, (a, b) in (still or {}).items():
        q[a:b, c] = q[a, c]
    phase = rng.integers(1, 8, size=(frames, n)).astype(np.int32)
    return np.arange(frames, dtype=np.int64), q.astype(np.float32), phase


@pytest.fixture
def fake_model():
    return make_fake_model(3)


@pytest.fixture
def recording(fake_model):
    return make_synthetic_recording(fake_model, frames=30, still={1: (5, 15), 2: (8, 30)})
