"""The whole rise, from lying on the ground to the device's 2 s stood-up hold, with the shipped (tuned) rise
parameters on the CPU: prone, supine and side-lying bodies of the nominal proportions and of both extremes of
the scenes' girth / arm / leg ranges, in one crowd of separate worlds for 25 s.

The benchmark (``benchmarks/rise_success.py``) measures the rate over thousands of trials; this test pins a
fixed set so that a change that breaks the rise fails the suite.
"""

from __future__ import annotations

import numpy as np
import pytest

import crowdrise as cr

SECONDS = 25.0
KINDS = ("prone", "supine", "side")
BODIES = {
    "nominal": cr.Morphology(),
    "thick, long arms, short legs": cr.Morphology(
        height=1.65, mass=85.0, girth_scale=1.25, arm_scale=1.05, leg_scale=0.95
    ),
    "slim, short arms, long legs": cr.Morphology(
        height=1.85, mass=60.0, girth_scale=0.85, arm_scale=0.95, leg_scale=1.05
    ),
}
MUST_STAND = 7
"""Of the 9 bodies, at least this many stand; every nominal body must. Measured on the CPU with the shipped
parameters: 7 of 9 (the slim, short-armed, long-legged body stays down from supine and from its side: the
benchmark's weakest bins)."""


@pytest.fixture(scope="module")
def lying():
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=False), seed=8, rise=True)
    labels = []
    for i, (name, morph) in enumerate(BODIES.items()):
        for j, kind in enumerate(KINDS):
            k = 3 * i + j
            builder.add_character(
                morph, position=(4.0 * k, 0.0), heading=0.9 * k, drop_height=0.05, lying=kind, seed=40 + k
            )
            labels.append(f"{name} {kind}")
    sim = cr.CrowdSimulator(builder.finalize(device="cpu"))
    sim.run(SECONDS)
    return labels, sim.metrics()


def test_lying_bodies_stand_up_within_25_s(lying):
    labels, m = lying
    fell = m["time_fallen"] >= 0.0
    assert fell.all(), "every lying body starts as fallen"
    stood = m["time_stood"] >= 0.0
    report = ", ".join(f"{lab}: {'stood' if s else 'down'}" for lab, s in zip(labels, stood, strict=True))
    assert stood[:3].all(), report
    assert stood.sum() >= MUST_STAND, report
    # a stood-up body held the hold after coming to rest and rising, inside the window
    t = m["time_stood"][stood]
    assert (t > 0.5).all() and (t + 2.0 <= SECONDS + 1e-6).all()
    assert (m["attempts"][stood] >= 1).all(), "a stand from lying is a rise (never 'caught itself')"
    assert (m["time_caught"] < 0.0).all()
    assert (m["time_quarantined"] < 0.0).all()
    assert np.isfinite(m["support_slip"]).all()
