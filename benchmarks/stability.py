"""Stability across body types: every corner of the morphology ranges, lying three ways, with the rise on.

    python benchmarks/stability.py --device cpu --seconds 10 --out benchmarks/results/stability_cpu.json

Each body type (height 0.5–2.5 m, mass 10–250 kg, strength 0.3–3×, the ranges ``Morphology`` accepts) is
spawned lying prone, supine and on its side, and once standing, each in its own world; the rise controller
works on the lying ones for ``--seconds``. A character is *unstable* when the device-side monitor quarantined
it (non-finite state or a body faster than the unstable speed). The workload check: the lying characters
must start phase 0 (the roll or the push-up) — a probe where nobody moves would prove nothing.

Prints flat ``name.metric value`` lines and writes a JSON file with one record per character.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import warp as wp
from rise_success import print_phase_counts, result_header  # the same progress line and JSON header

import crowdrise as cr

BODY_TYPES = (
    # (height [m], mass [kg], strength [1]): the corners and a few plausible people (children, heavy, strong)
    (0.5, 10.0, 1.0),
    (0.5, 20.0, 1.0),
    (0.75, 10.0, 1.0),
    (1.0, 16.0, 1.0),
    (1.0, 40.0, 1.0),
    (1.2, 30.0, 3.0),
    (1.75, 40.0, 1.0),
    (1.75, 70.0, 0.3),
    (1.75, 70.0, 3.0),
    (1.75, 150.0, 1.0),
    (1.75, 250.0, 1.0),
    (2.2, 120.0, 3.0),
    (2.5, 150.0, 1.0),
    (2.5, 250.0, 1.0),
)
POSES = ("prone", "supine", "side", "standing")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated time [s]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--types", type=int, default=len(BODY_TYPES), help="use the first N body types")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if not 1 <= args.types <= len(BODY_TYPES):
        ap.error(f"--types must be in [1, {len(BODY_TYPES)}]")
    wp.config.log_level = wp.LOG_WARNING
    device = wp.get_device(args.device)
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=False), seed=args.seed, rise=True)
    records = []
    for height, mass, strength in BODY_TYPES[: args.types]:
        morph = cr.Morphology(height=height, mass=mass, strength=strength)
        for pose in POSES:
            k = len(records)
            if pose == "standing":
                builder.add_character(morph, position=(3.0 * k, 0.0))
            else:
                builder.add_character(
                    morph, position=(3.0 * k, 0.0), drop_height=0.05, lying=pose, seed=args.seed * 1000 + 10 + k
                )
            records.append({"height_m": height, "mass_kg": mass, "strength": strength, "pose": pose})
    t0 = time.perf_counter()
    model = builder.finalize(device=args.device)
    build_s = time.perf_counter() - t0
    sim = cr.CrowdSimulator(model)
    n = model.character_count
    rolled = np.zeros(n, dtype=bool)
    frames = int(round(args.seconds * model.physics_config.fps))
    t0 = time.perf_counter()
    for f in range(frames):
        sim.step_frame()
        # host read-back each frame: a probe, not a throughput measurement
        rolled |= np.isin(sim.phases(), list(cr.PAPER_PHASE))
        if f % max(1, frames // 5) == 0:
            print_phase_counts(sim)
    wall = time.perf_counter() - t0
    m = sim.metrics()
    phases = sim.phases()
    for i, rec in enumerate(records):
        rec["final_phase"] = cr.RisePhase(int(phases[i])).name
        rec["started_rise"] = bool(rolled[i])
        rec["time_quarantined"] = round(float(m["time_quarantined"][i]), 4)
        rec["unstable"] = bool(m["time_quarantined"][i] >= 0.0)
    lying = [r for r in records if r["pose"] != "standing"]
    unstable = [r for r in records if r["unstable"]]
    workload_ok = all(r["started_rise"] for r in lying)
    summary = {
        **result_header("stability", device, model, args.seconds, args.seed),
        "characters": n,
        "body_types": args.types,
        "unstable": len(unstable),
        "unstable_lying": sum(r["unstable"] for r in lying),
        "unstable_standing": sum(r["unstable"] for r in records if r["pose"] == "standing"),
        "unstable_types": sorted({f"{r['height_m']} m {r['mass_kg']} kg x{r['strength']}" for r in unstable}),
        "workload_ok": workload_ok,
        "build_s": build_s,
        "wall_s": wall,
        "records": records,
    }
    for k, v in summary.items():
        if k != "records":
            print(f"stability.{k} {v}")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(summary, f, indent=1)
    if not workload_ok:
        print("stability: some lying characters never started a rise; the probe proves nothing", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
