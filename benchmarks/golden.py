"""Golden trajectories: a per-frame digest of every body transform and every character's phase.

    python benchmarks/golden.py rise --trials 112 --seed 0 --out golden_rise.json
    python benchmarks/golden.py scene plaza --seconds 8 --out golden_plaza.json
    python benchmarks/golden.py rise --trials 112 --seed 0 --check golden_rise.json

``rise`` runs the fallen rise benchmark's trials (``rise_success.build``); ``scene`` runs a packaged or TOML
scene (``--rise on|off`` overrides its ``characters.rise``). Each frame's digest is the SHA-256 of the body
transforms' float32 bytes and of the phases mapped to their paper-level group (``crowdrise.phase_group``:
STANDING, FALLING, SETTLING, RESTING, PHASE0, PHASE1, PHASE2, QUARANTINED), so a refactor of the controller
that keeps the physics bit for bit reproduces every digest, whatever it calls its sub-phases. ``--check``
reports the first frame that differs (exit 1).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import sys
import time

import numpy as np
import warp as wp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import crowdrise as cr


def _groups(phase: np.ndarray) -> np.ndarray:
    """Paper-level phase group per character (an int8 code, stable across sub-phase renumbering)."""
    return np.array([cr.phase_group(int(p)) for p in phase], dtype=np.int8)


def _model(args):
    if args.what == "rise":
        from rise_success import build

        model, _ = build(args.trials, args.seed, "cpu", "fallen")
        return model
    from crowdrise.scene import build_scene, load_scene

    scene = load_scene(args.name)
    if args.rise is not None:
        scene = dataclasses.replace(scene, characters=dataclasses.replace(scene.characters, rise=args.rise == "on"))
    return build_scene(scene, device="cpu")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("rise", "scene"))
    ap.add_argument("name", nargs="?", default="plaza", help="scene name or TOML file (scene only)")
    ap.add_argument("--trials", type=int, default=112)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=25.0)
    ap.add_argument("--rise", choices=("on", "off"), default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--check", default=None, help="golden JSON to compare against")
    args = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    model = _model(args)
    sim = cr.CrowdSimulator(model)
    frames = round(args.seconds * model.physics_config.fps)
    digests = []
    t0 = time.perf_counter()
    for _ in range(frames):
        sim.step_frame()
        h = hashlib.sha256(sim.body_transforms().astype(np.float32).tobytes())
        h.update(_groups(sim.phases()).tobytes())
        digests.append(h.hexdigest()[:16])
    wall = time.perf_counter() - t0
    result = {
        "benchmark": "golden",
        "what": args.what if args.what == "rise" else f"scene {args.name}",
        "trials": args.trials if args.what == "rise" else model.character_count,
        "seed": args.seed,
        "rise": args.rise,
        "frames": frames,
        "warp": wp.__version__,
        "wall_s": round(wall, 2),
        "final": digests[-1],
        "digests": digests,
    }
    print(f"golden.frames {frames}\ngolden.final {digests[-1]}\ngolden.wall_s {wall:.1f}")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=0)
    if args.check:
        with open(args.check) as f:
            ref = json.load(f)["digests"]
        for i, (a, b) in enumerate(zip(ref, digests, strict=False)):
            if a != b:
                print(f"golden.first_difference_frame {i}")
                return 1
        if len(ref) != len(digests):
            print(f"golden.frame_count_mismatch {len(ref)} {len(digests)}")
            return 1
        print("golden.identical 1")
    return 0


if __name__ == "__main__":
    sys.exit(main())
