"""Compares the physics solvers crowdrise supports: PD-held pose stability, contact penetration, speed.

    python benchmarks/solver_compare.py --device cpu --out benchmarks/results/solver_compare_cpu.json

Prints flat ``name.metric value`` lines and writes a JSON file. The default solver is chosen from these
numbers (see benchmarks/README.md).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import warp as wp

import crowdrise as cr
from crowdrise.measure import lowest_point


def _sim(solver: str, device: str, shared: bool, add):
    builder = cr.CrowdBuilder(cr.PhysicsConfig(solver=solver, shared_world=shared), seed=4)
    add(builder)
    model = builder.finalize(device=device)
    return model, cr.CrowdSimulator(model)


def stand_drift(solver, device, shared):
    _, sim = _sim(solver, device, shared, lambda b: b.add_character())
    z0 = float(sim.body_transforms()[0, 0, 2])  # spawn height (the rest pose, on the collision skin)
    drift = 0.0
    for _ in range(120):
        sim.step_frame()
        drift = max(drift, abs(float(sim.body_transforms()[0, 0, 2]) - z0))
    return drift


def drop(solver, device, shared):
    model, sim = _sim(solver, device, shared, lambda b: b.add_character(drop_height=0.5, seed=11))
    lows = []
    for _ in range(180):
        sim.step_frame()
        lows.append(lowest_point(sim.body_transforms()[0], model.layouts[0]))
    lows = np.array(lows)
    touch = int(np.argmax(lows < 0.005))
    return float(-lows.min()), float(-lows[touch + 15 :].min()), float(sim.metrics()["time_rested"][0])


def speed(solver, device, shared, count, frames):
    def add(b):
        b.add_character_grid(count, spacing=1.6)
        b.add_blast(center=(0.0, 0.0, 0.3), time=0.2, magnitude=50.0, radius=0.6 * np.sqrt(count) + 2.0)

    model, sim = _sim(solver, device, shared, add)
    for _ in range(3):  # warm-up (compile, graph capture)
        sim.step_frame()
    wp.synchronize_device(model.device)
    t0 = time.perf_counter()
    for _ in range(frames):
        sim.step_frame()
    wp.synchronize_device(model.device)
    wall = time.perf_counter() - t0
    steps = frames * model.physics_config.substeps
    fallen = int((sim.metrics()["time_fallen"] >= 0).sum())
    return {
        "char_steps_per_s": count * steps / wall,
        "realtime_factor": frames / model.physics_config.fps / wall,
        "ms_per_step": 1e3 * wall / steps,
        "fallen": fallen,
        "finite": bool(np.isfinite(sim.body_transforms()).all()),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--solvers", default="xpbd,mujoco")
    ap.add_argument("--counts", default="1,16,64")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    dev = wp.get_device(args.device)
    device_name = dev.name if dev.is_cuda else f"CPU ({platform.processor() or platform.machine()})"
    rows = []
    for solver in args.solvers.split(","):
        # MuJoCo C (CPU) steps only the first of several separate worlds; mujoco_warp (CUDA) needs them.
        shared = not (solver == "mujoco" and dev.is_cuda)
        row = {"solver": solver, "layout": "shared" if shared else "separate", "dt": cr.PhysicsConfig().dt}
        try:
            row["stand_drift_m"] = stand_drift(solver, args.device, shared)
            row["impact_penetration_m"], row["contact_penetration_m"], row["time_to_rest_s"] = drop(
                solver, args.device, shared
            )
            row["speed"] = {
                int(n): speed(solver, args.device, shared, int(n), args.frames) for n in args.counts.split(",")
            }
        except Exception as e:  # report and go on: a solver that cannot run here is a result too
            row["error"] = f"{type(e).__name__}: {e}"
        rows.append(row)
        for k, v in row.items():
            if isinstance(v, float):
                print(f"{solver}.{k} {v:.5g}")
            elif k == "speed":
                for n, s in v.items():
                    for mk, mv in s.items():
                        print(f"{solver}.n{n}.{mk} {mv:.5g}" if isinstance(mv, float) else f"{solver}.n{n}.{mk} {mv}")
            elif k == "error":
                print(f"{solver}.error {v}")
    result = {"device": device_name, "date": time.strftime("%Y-%m-%d"), "warp": wp.__version__, "rows": rows}
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
