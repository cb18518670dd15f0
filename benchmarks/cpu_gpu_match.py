"""Runs one small scene (standing, dropped, pushed, a blasted ring) and prints what happened to each character.

    python benchmarks/cpu_gpu_match.py --device cuda --out benchmarks/results/match_cuda.json

Run it on ``cpu`` and ``cuda`` and compare: the same phases should be reached at similar times.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import warp as wp

import crowdrise as cr


def build(device: str):
    builder = cr.CrowdBuilder(seed=3)
    builder.add_character(position=(0.0, 0.0))
    builder.add_character(position=(6.0, 0.0), drop_height=0.5, seed=11)
    builder.add_character(position=(12.0, 0.0))
    builder.add_push(time=0.5, force=(450.0, 0.0, 0.0), duration=0.2, character=2, body="chest")
    for k in range(6):
        a = 2 * math.pi * k / 6
        builder.add_character(position=(1.2 * math.cos(a), 14.0 + 1.2 * math.sin(a)), heading=a)
    builder.add_blast(center=(0.0, 14.0, 0.3), time=1.0, magnitude=60.0, radius=4.0, duration=0.15)
    return builder.finalize(device=device)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--check-graph", action="store_true", help="on CUDA, also run without graph capture and compare")
    args = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    model = build(args.device)
    sim = cr.CrowdSimulator(model)
    t0 = time.perf_counter()
    sim.run(args.seconds)
    wall = time.perf_counter() - t0
    m = sim.metrics()
    bq = sim.body_transforms()
    result = {
        "device": wp.get_device(args.device).name if wp.get_device(args.device).is_cuda else "cpu",
        "seconds": args.seconds,
        "wall_s": wall,
        "phase": [cr.RisePhase(int(p)).name for p in sim.phases()],
        "time_fallen": m["time_fallen"].round(3).tolist(),
        "time_rested": m["time_rested"].round(3).tolist(),
        "pelvis_height": bq[:, 0, 2].round(3).tolist(),
        "finite": bool(np.isfinite(bq).all()),
        "use_graph": bool(sim.use_graph),
    }
    if args.check_graph and sim.use_graph:
        # Same model, same launches without capture: a correct graph replays the identical kernel sequence.
        plain = cr.CrowdSimulator(build(args.device), use_graph=False)
        t0 = time.perf_counter()
        plain.run(args.seconds)
        result["wall_s_no_graph"] = time.perf_counter() - t0
        diff = np.abs(plain.body_transforms() - bq)
        result["graph_vs_no_graph_max_abs_diff"] = float(np.nanmax(diff))
        result["graph_vs_no_graph_phases_equal"] = bool((plain.phases() == sim.phases()).all())
    for k, v in result.items():
        print(f"match.{k} {v}")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
