"""Deterministic mode (``physics.deterministic``): two runs of the same crowd and seed give bit-identical states
and metrics. On the CPU every run is deterministic; the mode's job is the GPU, where it replaces atomics with
ordered accumulation (its GPU run-to-run identity is not yet measured)."""

from __future__ import annotations

import numpy as np

import crowdrise as cr
from crowdrise.scene import load_scene, parse_scene


def _run(deterministic: bool):
    builder = cr.CrowdBuilder(cr.PhysicsConfig(deterministic=deterministic), seed=3)
    builder.add_character_grid(6, spacing=1.2)
    builder.add_blast(center=(0.0, 0.0, 0.5), time=0.2, magnitude=80.0, radius=5.0, duration=0.1)
    sim = cr.CrowdSimulator(builder.finalize(device="cpu"))
    sim.run(1.0)
    return sim.body_transforms(), sim.state.metrics.numpy(), sim.phases()


def test_two_deterministic_runs_are_bit_identical():
    a, b = _run(True), _run(True)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert np.isfinite(a[0]).all()


def test_the_scene_key_and_its_default(tmp_path):
    assert load_scene("plaza").physics.deterministic is False
    scene = parse_scene({"physics": {"deterministic": True}}, file="s.toml")
    assert scene.physics.deterministic is True
