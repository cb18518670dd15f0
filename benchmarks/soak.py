"""Soak: a large shared-world crowd repeatedly knocked over for many simulated minutes.

    python benchmarks/soak.py --device cuda --characters 1000 --minutes 10 --out benchmarks/results/soak_cuda.json

The crowd spawns crouched or folded forward with the rise controller on (it stands up through the rise's
phases 1-2), then a blast at a random spot of the crowd every ``--blast-every`` seconds knocks part of it
over. Counted on the device every frame: falls (a character entering FALLING), rise attempts and rises
(entering STANDING from any other phase), and the phase each quarantined character was in when it was
quarantined; read back once per simulated minute with the phase counts, non-finite states, quarantined
characters, host and GPU memory. Per simulated minute it prints flat ``name.metric value`` lines; the JSON
holds the per-minute rows and the verdict: zero non-finite characters, no memory growth after the first minute
(within ``--memory-slack-mb``), the rise rate (rises per fall) per minute, and whether the crowd keeps getting
up: the fraction of (unquarantined) characters standing at the end of the last minute is at least
``STANDING_KEPT`` of the first minute's.

Exit status 1 when a character went non-finite, memory grew, nothing fell (the workload did not happen), or
the standing fraction decayed (knocked-down characters do not get back up).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import warp as wp
from throughput import device_name, gpu_memory_mb, host_memory_mb  # same probes as the throughput benchmark

import crowdrise as cr
from crowdrise.humanoid import BODY_NAMES, DOF_NAMES
from crowdrise.kernels.phases import in_rise, on_feet
from crowdrise.model import RisePhase
from crowdrise.phases import RISE_PHASES, STANDING_PHASES
from crowdrise.trials import crouch_pose

FALLING = wp.constant(int(RisePhase.FALLING))
QUARANTINED = wp.constant(int(RisePhase.QUARANTINED))
STANDING_KEPT = 0.8  # share of the first minute's standing fraction the last minute must keep [1]


@wp.kernel
def _snapshot(
    # Model:
    bodies_per: int,
    coords_per: int,
    dofs_per: int,
    dof_lower: wp.array2d[float],
    dof_upper: wp.array2d[float],
    # State in:
    body_qd_in: wp.array[wp.spatial_vector],
    joint_q_in: wp.array[float],
    joint_qd_in: wp.array[float],
    # Snapshot out (one row per character): [fastest body, DoF of the largest limit excess], [that body's
    # speed, the excess, the largest DoF speed]
    snap_int_out: wp.array2d[wp.int32],
    snap_float_out: wp.array2d[float],
):
    """Per character, this frame: its fastest body and that body's linear speed [m/s], the largest joint-limit
    excess [rad] and its DoF, and the largest DoF speed [rad/s]; kept to diagnose what preceded a quarantine."""
    c = wp.tid()
    best = float(-1.0)
    best_b = int(-1)
    for b in range(bodies_per):
        v = body_qd_in[c * bodies_per + b]
        sp = wp.length(wp.vec3(v[0], v[1], v[2]))
        if sp > best:
            best = sp
            best_b = b
    excess = float(-1.0e6)
    excess_k = int(-1)
    qd_max = float(0.0)
    n_dof = dof_lower.shape[1]
    for k in range(n_dof):
        q = joint_q_in[c * coords_per + (coords_per - n_dof) + k]
        e = wp.max(dof_lower[c, k] - q, q - dof_upper[c, k])
        if e > excess:
            excess = e
            excess_k = k
        qd_max = wp.max(qd_max, wp.abs(joint_qd_in[c * dofs_per + (dofs_per - n_dof) + k]))
    snap_int_out[c, 0] = best_b
    snap_int_out[c, 1] = excess_k
    snap_float_out[c, 0] = best
    snap_float_out[c, 1] = excess
    snap_float_out[c, 2] = qd_max


@wp.kernel
def _track_peak(count_in: wp.array[wp.int32], peak: wp.array[wp.int32]):
    """Running maximum of a device counter (contacts, broad-phase pairs), no host sync."""
    peak[0] = wp.max(peak[0], count_in[0])


@wp.kernel
def _count_transitions(
    # State in:
    phase_in: wp.array[wp.int32],
    # Counters (in place):
    last_phase: wp.array[wp.int32],
    fall_count: wp.array[wp.int32],
    rise_count: wp.array[wp.int32],
    rising_count: wp.array[wp.int32],
    quarantined_from: wp.array[wp.int32],
    # Snapshot of the previous frame (in) and what preceded each quarantine (out):
    snap_int: wp.array2d[wp.int32],
    snap_float: wp.array2d[float],
    quarantine_int: wp.array2d[wp.int32],
    quarantine_float: wp.array2d[float],
):
    """Per character: falls (entering FALLING), rises (getting on its feet, STANDING or RISEN, from any other
    phase), rise attempts (entering a rise phase from outside them) and the phase it was in when it was quarantined (-1:
    never). One launch per frame, no host sync."""
    c = wp.tid()
    p = phase_in[c]
    q = last_phase[c]
    if q >= 0:
        if p == FALLING and q != FALLING:
            fall_count[c] = fall_count[c] + 1
        if on_feet(p) == 1 and on_feet(q) == 0:
            rise_count[c] = rise_count[c] + 1
        if in_rise(p) == 1 and in_rise(q) == 0:
            rising_count[c] = rising_count[c] + 1
        if p == QUARANTINED and q != QUARANTINED:
            quarantined_from[c] = q
            for j in range(snap_int.shape[1]):
                quarantine_int[c, j] = snap_int[c, j]
            for j in range(snap_float.shape[1]):
                quarantine_float[c, j] = snap_float[c, j]
    last_phase[c] = p


def build(count: int, minutes: float, blast_every: float, seed: int, device: str):
    rng = np.random.default_rng(seed)
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=True), seed=seed, rise=True)
    spacing = 1.6
    side = math.ceil(math.sqrt(count))
    half = 0.5 * (side - 1) * spacing
    for i in range(count):
        r, c = divmod(i, side)
        morph = cr.Morphology(height=float(rng.uniform(1.45, 2.05)), mass=float(rng.uniform(50.0, 95.0)))
        builder.add_character(
            morph,
            position=(c * spacing - half, r * spacing - half),
            heading=float(rng.uniform(-math.pi, math.pi)),
            pose=crouch_pose(rng),
            start_phase="crawling",
        )
    t = blast_every
    blasts = []
    while t < 60.0 * minutes - 1.0:
        centre = (float(rng.uniform(-half, half)), float(rng.uniform(-half, half)), 0.4)
        builder.add_blast(center=centre, time=t, magnitude=35.0, radius=3.5, duration=0.15)
        blasts.append({"time": t, "center": centre})
        t += blast_every
    return builder.finalize(device=device), blasts


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--characters", type=int, default=1000)
    ap.add_argument("--minutes", type=float, default=10.0, help="simulated minutes")
    ap.add_argument("--blast-every", type=float, default=15.0, help="seconds between blasts")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--inject-fault",
        type=float,
        default=None,
        metavar="SECONDS",
        help="fault injection for tests: at this time character 0's pelvis is given a 100 m/s velocity",
    )
    ap.add_argument("--memory-slack-mb", type=float, default=64.0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()

    wp.init()
    t0 = time.perf_counter()
    model, blasts = build(args.characters, args.minutes, args.blast_every, args.seed, args.device)
    sim = cr.CrowdSimulator(model)
    build_s = time.perf_counter() - t0
    dev = model.device
    name = device_name(dev)
    print(f"soak.device {name}")
    print(f"soak.characters {args.characters}")
    print(f"soak.build_s {build_s:.2f}")

    fps = model.physics_config.fps
    total_frames = round(60.0 * args.minutes * fps)
    minute_frames = min(round(60.0 * fps), total_frames)  # one row per simulated minute (or one for a short run)
    n = model.character_count
    last = wp.full(n, -1, dtype=wp.int32, device=dev)
    fall_count = wp.zeros(n, dtype=wp.int32, device=dev)
    rise_count = wp.zeros(n, dtype=wp.int32, device=dev)
    rising_count = wp.zeros(n, dtype=wp.int32, device=dev)
    quarantined_from = wp.full(n, -1, dtype=wp.int32, device=dev)
    snap_int = wp.full((n, 2), -1, dtype=wp.int32, device=dev)
    snap_float = wp.zeros((n, 3), dtype=float, device=dev)
    quarantine_int = wp.full((n, 2), -1, dtype=wp.int32, device=dev)
    quarantine_float = wp.zeros((n, 3), dtype=float, device=dev)
    phys = model.physics
    per = (phys.body_count // n, phys.joint_coord_count // n, phys.joint_dof_count // n)
    # contact buffers: did a pile ever fill them? (dropped contacts let bodies interpenetrate and be ejected)
    pipe = getattr(sim, "pipeline", None)
    contact_peak = wp.zeros(1, dtype=wp.int32, device=dev)
    pair_peak = wp.zeros(1, dtype=wp.int32, device=dev)
    inject_frame = None if args.inject_fault is None else max(1, round(args.inject_fault * fps))
    rows = []
    seen = np.zeros(3, dtype=np.int64)
    wall0 = time.perf_counter()
    minute_start_wall = wall0
    for frame in range(1, total_frames + 1):
        if inject_frame is not None and frame == inject_frame:
            qd = sim.state.physics.body_qd.numpy()
            qd[0, :3] = (100.0, 0.0, 0.0)  # a deliberate fault (not a controller action): must be quarantined
            sim.state.physics.body_qd.assign(qd)
        sim.step_frame()
        wp.launch(
            _count_transitions,
            dim=n,
            inputs=[sim.state.phase],
            outputs=[
                last,
                fall_count,
                rise_count,
                rising_count,
                quarantined_from,
                snap_int,
                snap_float,
                quarantine_int,
                quarantine_float,
            ],
            device=dev,
        )
        if pipe is not None:
            wp.launch(_track_peak, dim=1, inputs=[sim.contacts.rigid_contact_count, contact_peak], device=dev)
            wp.launch(_track_peak, dim=1, inputs=[pipe.broad_phase_pair_count, pair_peak], device=dev)
        wp.launch(
            _snapshot,
            dim=n,
            inputs=[
                *per,
                model.dof_lower,
                model.dof_upper,
                sim.state.physics.body_qd,
                sim.state.physics.joint_q,
                sim.state.physics.joint_qd,
            ],
            outputs=[snap_int, snap_float],
            device=dev,
        )
        if frame % minute_frames == 0:
            ph = sim.phases()
            now = np.array([int(a.numpy().sum()) for a in (fall_count, rise_count, rising_count)])
            falls, rises, attempts = (now - seen).tolist()
            seen = now
            q = sim.body_transforms()
            finite = np.isfinite(q).all(axis=(1, 2))
            host_peak, host_now = host_memory_mb()
            gpu_now, gpu_high = gpu_memory_mb(dev)
            wall = time.perf_counter() - minute_start_wall
            minute_start_wall = time.perf_counter()
            counts = {p.name: int((ph == p).sum()) for p in RisePhase if p != RisePhase.NONE}
            row = {
                "minute": frame // minute_frames,
                "falls": falls,
                "rises": rises,
                "rise_attempts": attempts,
                "rise_rate": rises / falls if falls else None,
                "non_finite": int((~finite).sum()),
                "quarantined": counts["QUARANTINED"],
                "standing": sum(counts[p.name] for p in STANDING_PHASES),
                "down": counts["SETTLING"] + counts["RESTING"] + counts["FALLING"],
                "rising": sum(counts[p.name] for p in RISE_PHASES),
                "phases": counts,
                "host_rss_mb": host_now,
                "host_peak_mb": host_peak,
                "gpu_mem_mb": gpu_now,
                "gpu_mem_high_mb": gpu_high,
                "wall_s": wall,
            }
            rows.append(row)
            m = row["minute"]
            keys = ("falls", "rise_attempts", "rises", "standing", "down", "rising", "non_finite", "quarantined")
            for key in (*keys, "host_rss_mb"):
                print(f"soak.minute{m}.{key} {row[key]}")
            if gpu_now is not None:
                print(f"soak.minute{m}.gpu_mem_mb {gpu_now:.1f}")
            print(f"soak.minute{m}.wall_s {wall:.1f}", flush=True)
    wall_total = time.perf_counter() - wall0

    rss = [r["host_rss_mb"] for r in rows]
    gpu = [r["gpu_mem_mb"] for r in rows if r["gpu_mem_mb"] is not None]
    host_growth = max(rss[1:] or rss) - rss[0] if rss else 0.0
    gpu_growth = (max(gpu[1:] or gpu) - gpu[0]) if gpu else 0.0
    total_falls = sum(r["falls"] for r in rows)
    total_rises = sum(r["rises"] for r in rows)
    non_finite = max((r["non_finite"] for r in rows), default=0)
    q_from = quarantined_from.numpy()
    quarantined_in = {RisePhase(int(p)).name: int((q_from == p).sum()) for p in np.unique(q_from[q_from >= 0])}
    # what preceded each quarantine (the frame before): fastest body and its speed, worst joint-limit excess
    qi, qf = quarantine_int.numpy(), quarantine_float.numpy()
    preceding = [
        {
            "character": int(c),
            "from_phase": RisePhase(int(q_from[c])).name,
            "fastest_body": BODY_NAMES[qi[c, 0]] if 0 <= qi[c, 0] < len(BODY_NAMES) else None,
            "fastest_body_speed_m_s": round(float(qf[c, 0]), 3),
            "worst_limit_dof": DOF_NAMES[qi[c, 1]] if 0 <= qi[c, 1] < len(DOF_NAMES) else None,
            "worst_limit_excess_rad": round(float(qf[c, 1]), 3),
            "max_dof_speed_rad_s": round(float(qf[c, 2]), 2),
        }
        for c in np.nonzero(q_from >= 0)[0]
    ]
    # of the characters not quarantined, the fraction on their feet at the end of each minute
    standing = [r["standing"] / max(args.characters - r["quarantined"], 1) for r in rows]
    verdict = {
        "zero_non_finite": non_finite == 0,
        "quarantined_at_end": rows[-1]["quarantined"] if rows else 0,
        "quarantined_from_phase": quarantined_in,
        "quarantine_preceded_by": preceding,
        "contact_buffers": None
        if pipe is None
        else {
            "rigid_contacts_peak": int(contact_peak.numpy()[0]),
            "rigid_contact_max": int(sim.contacts.rigid_contact_max),
            "candidate_pairs_peak": int(pair_peak.numpy()[0]),
            "candidate_pairs_max": int(pipe.shape_pairs_max),
        },
        "host_memory_growth_mb": host_growth,
        "gpu_memory_growth_mb": gpu_growth,
        "no_memory_growth": host_growth <= args.memory_slack_mb and gpu_growth <= args.memory_slack_mb,
        "falls": total_falls,
        "rises": total_rises,
        "rise_rate_per_minute": [r["rise_rate"] for r in rows],
        "standing_fraction_per_minute": standing,
        # the crowd keeps getting up: the last minute's standing fraction is at least STANDING_KEPT of the first's
        # (None for a single-minute run)
        "standing_stable": None if len(standing) < 2 else standing[-1] >= STANDING_KEPT * standing[0],
        "workload_ok": total_falls > 0,
    }
    for k, v in verdict.items():
        if isinstance(v, dict):
            for key, count in v.items():
                print(f"soak.{k}.{key} {count}")
        elif isinstance(v, list):
            if k == "standing_fraction_per_minute":
                print(f"soak.{k} {' '.join(f'{x:.3f}' for x in v)}")
        else:
            print(f"soak.{k} {v}")
    print(f"soak.wall_s {wall_total:.1f}")
    print(f"soak.realtime_factor {60.0 * args.minutes / wall_total:.2f}")
    result = {
        "benchmark": "soak",
        "device": name,
        "date": time.strftime("%Y-%m-%d"),
        "warp": wp.__version__,
        "characters": args.characters,
        "minutes": args.minutes,
        "blast_every_s": args.blast_every,
        "blasts": len(blasts),
        "dt": model.dt,
        "seed": args.seed,
        "build_s": build_s,
        "wall_s": wall_total,
        "verdict": verdict,
        "rows": rows,
    }
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    ok = (
        verdict["zero_non_finite"]
        and verdict["no_memory_growth"]
        and verdict["workload_ok"]
        and verdict["standing_stable"] is not False
    )
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
