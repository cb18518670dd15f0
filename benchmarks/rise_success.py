"""Rise success: fallen characters made by real perturbations, each left to pick itself up.

    python benchmarks/rise_success.py --trials 256 --seed 0 --device cpu --out benchmarks/results/rise_cpu.json

Each trial is one character in its own world, body height 0.8–1.2× and mass 0.7–1.4× of nominal (girth, the
limbs' and trunk's thickness, and the arms' and legs' length scales 1.0 unless ``--girth``, ``--arm-scale`` or
``--leg-scale`` gives a value or a range to draw from; the scenes draw 0.85–1.25, 0.95–1.05, 0.95–1.05), knocked
down by one of: a push from a random direction, a trip (the foot pulled back under a forward push), a radial
blast, a drop from a random orientation, or lying prone, supine or on its side. The rise controller is on.
A trial succeeds when the character *stood up* (pelvis ≥ 0.9 × standing height, torso within 15°, CoM over
the feet, held 2 s — measured on the device) after a rise; a trial whose body got back on its feet without
resting or any rise phase caught itself: that outcome is counted apart (``caught_itself``) and left out of the
success rate. Rise parameters: ``--rise-params`` (the packaged tuned set by default). ``--start crouch`` instead
spawns every character crouched in the rise's phase 2 (feet flat, hands free) and measures that phase alone;
``--start phase1`` spawns it crouched or folded forward with the hands reaching to the ground (phase 1, then
phase 2). In those two modes success is: standing at the end, pelvis ≥ 0.9 × standing height, never fallen.

Prints flat ``name.metric value`` lines and writes a JSON file with the summary and one record per trial.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import platform
import time

import numpy as np
import warp as wp

import crowdrise as cr
from crowdrise.kernels.phases import on_feet
from crowdrise.phases import STANDING_PHASES
from crowdrise.provenance import source_commit
from crowdrise.trials import PROPORTIONS, add_trial, draw_trials

STEPS = ("none", "roll", "push_up", "tuck", "phase1", "phase2", "stood_up")
"""How far a rise got (furthest step of any attempt): phase 0's roll to the front (ROLLING, ROLL_LANDING), its
push-up onto hands and knees (PUSH_UP), its tuck of the feet under the body (TUCK), phase 1 (CRAWLING), phase 2
(LIFTING), standing after phase 2."""


@wp.kernel
def _track_furthest(
    # State in:
    phase_in: wp.array[wp.int32],
    # Tracker (in place):
    last_phase: wp.array[wp.int32],
    furthest: wp.array[wp.int32],
):
    """Per character, the furthest :data:`STEPS` index reached so far (one launch per frame, no host sync)."""
    c = wp.tid()
    p = phase_in[c]
    step = int(0)
    if p == cr.RisePhase.ROLLING or p == cr.RisePhase.ROLL_LANDING:
        step = 1
    elif p == cr.RisePhase.PUSH_UP:
        step = 2
    elif p == cr.RisePhase.TUCK:
        step = 3
    elif p == cr.RisePhase.CRAWLING:
        step = 4
    elif p == cr.RisePhase.LIFTING:
        step = 5
    elif on_feet(p) == 1 and last_phase[c] == cr.RisePhase.LIFTING:
        step = 6
    furthest[c] = wp.max(furthest[c], step)
    last_phase[c] = p


def build(
    trials: int,
    seed: int,
    device: str,
    start: str,
    spacing: float = 4.0,
    rise_params=None,
    deterministic: bool = False,
    **spans,
):
    """The trials' crowd (separate worlds, on a grid ``spacing`` apart) and one record per trial."""
    physics = cr.PhysicsConfig(shared_world=False, deterministic=deterministic)
    builder = cr.CrowdBuilder(physics, seed=seed, rise=True, rise_params=rise_params)
    cols = max(1, int(math.ceil(math.sqrt(trials))))
    drawn = draw_trials(trials, seed, start, spans)
    for i, trial in enumerate(drawn):
        add_trial(builder, trial, (spacing * (i % cols), spacing * (i // cols)), seed + i)
    return builder.finalize(device=device), [t.record for t in drawn]


def result_header(benchmark: str, device, model, seconds: float, seed: int, **first) -> dict:
    """The keys every rise benchmark's JSON starts with (``first`` goes right after ``benchmark``)."""
    return {
        "benchmark": benchmark,
        **first,
        "device": device.name if device.is_cuda else f"cpu ({platform.processor() or platform.machine()})",
        "date": time.strftime("%Y-%m-%d"),
        "warp": wp.__version__,
        "dt": model.dt,
        "seconds": seconds,
        "seed": seed,
    }


def print_phase_counts(sim: cr.CrowdSimulator):
    """Progress line: the simulated time and how many characters are in each phase."""
    counts = sim.phase_counts()
    print(f"# t={sim.time:5.1f}s " + " ".join(f"{k}={v}" for k, v in counts.items() if v), flush=True)


def _by_bin(valid: list[dict], key: str, span: tuple[float, float], bins: int = 4) -> dict:
    """Success rate per bin of record ``key`` (four equal bins over the drawn range; empty without a range)."""
    if span[1] <= span[0]:
        return {}
    edges = np.linspace(span[0], span[1], bins + 1)
    out = {}
    for lo, hi in itertools.pairwise(edges):
        rows = [r for r in valid if lo <= r[key] < hi or (hi == edges[-1] and r[key] == hi)]
        if rows:
            out[f"{lo:.3f}-{hi:.3f}"] = float(np.mean([r["success"] for r in rows]))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seconds", type=float, default=25.0, help="simulated time per trial [s]")
    ap.add_argument(
        "--start",
        choices=("fallen", "crouch", "phase1"),
        default="fallen",
        help="fallen: the whole rise; crouch: phase 2 alone; phase1: from hands-down crouches and folds",
    )
    for key, field, what, scenes in PROPORTIONS:
        ap.add_argument(
            "--" + key.replace("_", "-"),
            default="1.0",
            metavar="S|LO,HI",
            help=f"{what} (Morphology.{field}): one value, or a range drawn uniformly per trial (the scenes draw "
            f"{scenes}); default 1.0",
        )
    ap.add_argument(
        "--rise-params",
        default="tuned",
        metavar="NAME|FILE",
        help="rise parameters: tuned (the packaged set, default), untuned, or a parameter file",
    )
    ap.add_argument("--deterministic", action="store_true", help="PhysicsConfig.deterministic (bit-identical reruns)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.trials < 1:
        ap.error("--trials must be >= 1")
    spans = {}
    for key, field, *_ in PROPORTIONS:
        flag, text = "--" + key.replace("_", "-"), getattr(args, key)
        lo, hi = cr.Morphology.RANGES[field]
        try:
            span = tuple(float(x) for x in text.split(","))
            span = span * 2 if len(span) == 1 else span
            if len(span) != 2 or not (lo <= span[0] <= span[1] <= hi):
                raise ValueError
        except ValueError:
            ap.error(f"{flag} {text!r}: one value or LO,HI with {lo} <= LO <= HI <= {hi}")
        spans[key] = span
    wp.config.log_level = wp.LOG_WARNING
    device = wp.get_device(args.device)
    t0 = time.perf_counter()
    try:
        params = cr.load_rise_params(args.rise_params)
    except ValueError as e:
        ap.error(str(e))
    model, records = build(
        args.trials, args.seed, args.device, args.start, rise_params=params, deterministic=args.deterministic, **spans
    )
    build_s = time.perf_counter() - t0
    sim = cr.CrowdSimulator(model)
    n = model.character_count
    first_standing = np.full(n, -1.0)
    last_phase = wp.full(n, -1, dtype=wp.int32, device=model.device)
    furthest = wp.zeros(n, dtype=wp.int32, device=model.device)
    frames = int(round(args.seconds * model.physics_config.fps))
    t0 = time.perf_counter()
    for f in range(frames):
        sim.step_frame()
        wp.launch(
            _track_furthest,
            dim=n,
            inputs=[sim.state.phase],
            outputs=[last_phase, furthest],
            device=model.device,
        )
        if args.start != "fallen":
            ph = sim.phases()
            hit = np.isin(ph, STANDING_PHASES) & (first_standing < 0)
            first_standing[hit] = sim.time
        if f % max(1, frames // 10) == 0:
            print_phase_counts(sim)
    wall = time.perf_counter() - t0
    m = sim.metrics()
    phases = sim.phases()
    pelvis = sim.body_transforms()[:, 0, 2]
    stand_h = model.character_stand_pelvis_height.numpy()
    reached = furthest.numpy()
    times = []
    for i, rec in enumerate(records):
        row = {k: float(np.round(v[i], 4)) for k, v in m.items()}
        rec.update(row)
        rec["final_phase"] = cr.RisePhase(int(phases[i])).name
        on_feet_now = phases[i] in STANDING_PHASES
        rec["furthest_step"] = STEPS[int(reached[i])]
        rec["final_pelvis_ratio"] = round(float(pelvis[i] / stand_h[i]), 4)
        if args.start != "fallen":
            # standing at the end, pelvis up, never fallen (a fall after standing up is a failure too)
            ok = on_feet_now and rec["final_pelvis_ratio"] >= 0.9 and m["time_fallen"][i] < 0.0
            tts = float(first_standing[i]) if ok else None
        else:
            fell = m["time_fallen"][i] >= 0.0
            caught = bool(fell and m["time_caught"][i] >= 0.0 and m["time_stood"][i] < 0.0)
            rec["fell"] = bool(fell)
            # a body that fell and got back on its feet without resting or any rise phase caught itself: its own
            # outcome, not a rise (it needed none), so it is left out of the rise's trials
            rec["outcome"] = (
                "never_fell"
                if not fell
                else "rose"
                if m["time_stood"][i] >= 0.0
                else ("caught_itself" if caught else "down")
            )
            ok = rec["outcome"] == "rose"
            # time to stand: from coming to rest (the paper waits for rest) to the start of the 2 s stood hold;
            # a character that caught itself without ever resting counts from its fall
            t_from = m["time_rested"][i] if m["time_rested"][i] >= 0.0 else m["time_fallen"][i]
            tts = float(m["time_stood"][i] - t_from) if ok else None
        rec["success"] = bool(ok)
        rec["time_to_stand_s"] = None if tts is None else round(tts, 4)
        if tts is not None:
            times.append(tts)
    valid = [r for r in records if r.get("fell", True) and r.get("outcome") != "caught_itself"]
    successes = [r for r in valid if r["success"]]
    rise_t = np.array([r["rise_time"] for r in valid])
    bal = np.array([r["balanced_time"] for r in valid])
    slip = np.array([r["support_slip"] for r in valid])
    summary = {
        **result_header(
            "rise_success",
            device,
            model,
            args.seconds,
            args.seed,
            start=args.start,
            rise_params=args.rise_params,
            deterministic=args.deterministic,
            **{key: list(span) for key, span in spans.items()},
        ),
        "trials": len(records),
        "valid_trials": len(valid),
        "caught_itself": sum(r.get("outcome") == "caught_itself" for r in records),
        "success_rate": len(successes) / max(1, len(valid)),
        "time_to_stand_median_s": float(np.median(times)) if times else None,
        "time_to_stand_p95_s": float(np.percentile(times, 95)) if times else None,
        "balanced_fraction": float(bal.sum() / rise_t.sum()) if rise_t.sum() > 0 else None,
        "slip_median_m": float(np.median(slip)) if len(slip) else None,
        "quarantined": int((m["time_quarantined"] >= 0).sum()),
        "success_by_kind": {
            k: float(np.mean([r["success"] for r in valid if r["kind"] == k]))
            for k in sorted({r["kind"] for r in valid})
        },
        # with a drawn range: success in four equal bins of it ("lo-hi" keys), to show which bodies fail
        **{f"success_by_{key}": _by_bin(valid, key, span) for key, span in spans.items()},
        # the funnel: fraction of valid trials whose rise got at least this far
        "reached": {
            step: float(np.mean([STEPS.index(r["furthest_step"]) >= k for r in valid])) if valid else 0.0
            for k, step in enumerate(STEPS)
            if k > 0
        },
        "commit": source_commit(),
        "build_s": build_s,
        "wall_s": wall,
        "records": records,
    }
    for k, v in summary.items():
        if k == "records":
            continue
        if isinstance(v, dict):
            for kk, vv in v.items():
                print(f"rise.{k}.{kk} {vv}")
        else:
            print(f"rise.{k} {v}")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(summary, f, indent=1)


if __name__ == "__main__":
    main()
