"""``crowdrise tune``: a population search (CMA-ES) over a subset of the rise parameter table, on the GPU.

Each tuned parameter is its base value plus a linear term in the normalised body features
(:data:`~crowdrise.rise_params.MORPHOLOGY_FEATURES`), clamped to its range: the controller stays the paper's
model-based controller, with constants that depend on the body. A generation draws fresh fallen trials (the
scenes' body proportions), builds one crowd in separate worlds with every candidate on the same trials (common
random numbers), simulates it in one launch per substep until every trial has stood up or can no longer succeed,
and scores each candidate. Only controller parameters move: never strength, torque limits, masses, friction,
gravity or solver settings.

The optimizer is ``cmaes`` (a small, numpy-only, well-tested CMA-ES whose state pickles, so a search
checkpoints after every generation and resumes on another machine); ``cma`` is the reference implementation but
brings more machinery than an ask/tell loop needs.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pickle
import platform
import time
from dataclasses import dataclass, field

import numpy as np

from .atomic import write_atomic
from .provenance import source_commit
from .rise_params import _SPECS, FEATURE_NAMES, RiseParams, RiseParamSet

__all__ = ["DEFAULT_TUNED", "TuneConfig", "evaluate", "tune"]

DEFAULT_TUNED = (
    "push_hand_out",
    "push_arm_ext",
    "push_chest_up",
    "tuck_hop_rate",
    "tuck_up_hip",
    "tuck_down_hip",
    "tuck_arm_ext",
    "lift_rate",
    "retry_backoff",
    "retry_flip_roll",
    "roll_prep",
    "roll_cross",
    "roll_over",
    "roll_bridge_knee",
)
"""Parameters ``crowdrise tune`` searches unless told otherwise: the push-up, tuck and lift constants that the
shipped set tuned, the retries, and the roll from the back (supine starts are the weakest: about 38 % with the
scenes' proportions, ``benchmarks/results/rise_fallen_proportions_cuda_s0.json``)."""

SUCCESS_WINDOW = 10.0
"""A trial succeeds when it stands (the 2 s hold starts) within this long of coming to rest [s]."""
STAND_HOLD = 2.0
"""The stood-up hold [s] (``kernels/standing.py``)."""
BASE_STEP = 0.15
"""One unit of a base coordinate moves the parameter by this fraction of its range."""
SLOPE_STEP = 0.05
"""One unit of a slope coordinate is this fraction of the parameter's range per unit of the feature."""


@dataclass(frozen=True)
class TuneConfig:
    """What a search tunes and on what."""

    params: tuple[str, ...] = DEFAULT_TUNED
    """Rise parameters searched (names of :data:`~crowdrise.RISE_PARAMETERS`)."""
    features: tuple[str, ...] = ("girth", "arm")
    """Body features each parameter may depend on linearly (empty: one value for every body)."""
    population: int = 32
    """Candidates per generation."""
    trials: int = 64
    """Trials per candidate per generation (the same for every candidate)."""
    generations: int = 30
    """Generations to run."""
    seconds: float = 25.0
    """Longest simulated time of a generation [s] (it ends earlier once every trial is decided)."""
    seed: int = 0
    """Seed of the optimizer; generation g draws its trials with seed ``trial_seed_base + g``."""
    trial_seed_base: int = 100_000
    """First trial seed (kept away from the benchmark's held-out seeds 0-99)."""
    sigma: float = 0.5
    """Initial CMA-ES step size in the normalised coordinates."""
    device: str = "cuda:0"
    """Warp device."""
    spans: dict = field(
        default_factory=lambda: {"girth": (0.85, 1.25), "arm_scale": (0.95, 1.05), "leg_scale": (0.95, 1.05)}
    )
    """Body proportion ranges of the trials (the scenes')."""

    def validate(self):
        for name in self.params:
            if name not in _SPECS:
                raise ValueError(f"tune: unknown rise parameter {name!r}")
        for f in self.features:
            if f not in FEATURE_NAMES:
                raise ValueError(f"tune: unknown feature {f!r}; allowed: {', '.join(FEATURE_NAMES)}")
        if self.population < 2 or self.trials < 1 or self.generations < 1 or self.seconds <= 0.0:
            raise ValueError("tune: population >= 2, trials >= 1, generations >= 1 and seconds > 0 are required")

    @property
    def dimension(self) -> int:
        return len(self.params) * (1 + len(self.features))


def decode(x: np.ndarray, cfg: TuneConfig, start: RiseParamSet | None = None) -> RiseParamSet:
    """The parameter set of a search point ``x`` (normalised: 0 is ``start``, the defaults if None)."""
    start = start or RiseParamSet()
    base = dict(start.base)
    slopes = {k: dict(v) for k, v in start.slopes.items()}
    stride = 1 + len(cfg.features)
    for j, name in enumerate(cfg.params):
        spec = _SPECS[name]
        span = spec.hi - spec.lo
        base[name] = float(np.clip(base[name] + BASE_STEP * span * x[j * stride], spec.lo, spec.hi))
        terms = slopes.setdefault(name, {})
        for k, f in enumerate(cfg.features):
            terms[f] = terms.get(f, 0.0) + SLOPE_STEP * span * float(x[j * stride + 1 + k])
    return RiseParamSet(RiseParams(base), slopes)


def evaluate(sets: list[RiseParamSet], cfg: TuneConfig, trial_seed: int, progress=None) -> list[dict]:
    """Runs every parameter set on the same freshly drawn trials in one crowd; returns each set's score terms.

    Terms per set: ``success`` (fraction of fallen trials standing within SUCCESS_WINDOW of rest),
    ``time_to_stand_s`` (median over successes), ``slip_m`` (median support slip), ``limit_s`` (mean time past
    a joint limit) and ``score`` (success first, then faster, then less slip and limit time).
    """
    import warp as wp

    from .builder import CrowdBuilder
    from .config import PhysicsConfig
    from .simulator import CrowdSimulator
    from .trials import add_trial, draw_trials

    drawn = draw_trials(cfg.trials, trial_seed, "fallen", cfg.spans)
    builder = CrowdBuilder(PhysicsConfig(shared_world=False), seed=trial_seed, rise=True, rise_params="untuned")
    n = len(sets) * len(drawn)
    cols = max(1, math.ceil(math.sqrt(n)))
    for j, s in enumerate(sets):
        for i, trial in enumerate(drawn):
            k = j * len(drawn) + i
            add_trial(
                builder,
                trial,
                (4.0 * (k % cols), 4.0 * (k // cols)),
                trial_seed + i,
                s.for_morphology(trial.morphology),
            )
    model = builder.finalize(device=cfg.device)
    sim = CrowdSimulator(model)
    fps = model.physics_config.fps
    col = {name: i for i, name in enumerate(("time_fallen", "time_rested", "time_stood", "time_caught"))}
    from .model import METRIC_NAMES

    idx = [METRIC_NAMES.index(k) for k in col]
    while sim.time < cfg.seconds:
        for _ in range(int(fps)):
            sim.step_frame()
        m = sim.state.metrics.numpy()[:, idx]
        fallen, rested, stood, caught = m[:, 0], m[:, 1], m[:, 2], m[:, 3]
        t_from = np.where(rested >= 0.0, rested, fallen)
        decided = (stood >= 0.0) | (caught >= 0.0) | ((fallen < 0.0) & (sim.time > 3.0))
        decided |= (fallen >= 0.0) & (t_from >= 0.0) & (sim.time > t_from + SUCCESS_WINDOW + STAND_HOLD)
        if progress:
            progress(sim.time, int(decided.sum()), n)
        if decided.all():
            break
    wp.synchronize_device(model.device)
    metrics = sim.metrics()
    out = []
    for j in range(len(sets)):
        sl = slice(j * len(drawn), (j + 1) * len(drawn))
        fallen = metrics["time_fallen"][sl]
        # a body that caught itself needed no rise: not one of the rise's trials
        valid = (fallen >= 0.0) & ~((metrics["time_caught"][sl] >= 0.0) & (metrics["time_stood"][sl] < 0.0))
        rested = metrics["time_rested"][sl]
        stood = metrics["time_stood"][sl]
        t_from = np.where(rested >= 0.0, rested, fallen)
        tts = stood - t_from
        ok = valid & (stood >= 0.0) & (tts <= SUCCESS_WINDOW)
        nv = max(1, int(valid.sum()))
        success = float(ok.sum()) / nv
        med_tts = float(np.median(tts[ok])) if ok.any() else SUCCESS_WINDOW
        slip = float(np.median(metrics["support_slip"][sl][valid])) if valid.any() else 0.0
        limit = float(np.mean(metrics["limit_violation_time"][sl][valid])) if valid.any() else 0.0
        score = success - 0.01 * med_tts - 0.02 * min(slip, 5.0) - 0.02 * min(limit, 5.0)
        out.append(
            {
                "score": score,
                "success": success,
                "time_to_stand_s": med_tts,
                "slip_m": slip,
                "limit_s": limit,
                "valid": int(valid.sum()),
            }
        )
    return out


def tune(cfg: TuneConfig, out: str, *, checkpoint: str | None = None, resume: bool = False, log=print) -> RiseParamSet:
    """Runs (or resumes) a search and writes the best parameter set to ``out`` (TOML with provenance).

    Args:
        cfg: What to tune and on what.
        out: Parameter file to write (atomically).
        checkpoint: Checkpoint file (default: ``out`` + ``.ckpt``), rewritten after every generation.
        resume: Continue from the checkpoint (its configuration wins; ``cfg.generations`` may extend it).
        log: Where progress lines go.
    """
    from cmaes import CMA

    cfg.validate()
    checkpoint = checkpoint or f"{out}.ckpt"
    if resume:
        if not os.path.exists(checkpoint):
            raise FileNotFoundError(f"tune --resume: no checkpoint {checkpoint}")
        with open(checkpoint, "rb") as f:
            state = pickle.load(f)
        cfg = dataclasses.replace(state["cfg"], generations=max(cfg.generations, state["cfg"].generations))
        log(f"# resumed {checkpoint} at generation {state['generation']}")
    else:
        dim = cfg.dimension
        optimizer = CMA(
            mean=np.zeros(dim),
            sigma=cfg.sigma,
            bounds=np.tile([-4.0, 4.0], (dim, 1)),
            seed=cfg.seed,
            population_size=cfg.population,
        )
        state = {"cfg": cfg, "optimizer": optimizer, "generation": 0, "history": [], "best": None}
    optimizer = state["optimizer"]
    if "rng" in state:
        # cmaes leaves its random generator out of a pickle (and starts an unseeded one); the checkpoint keeps
        # it beside the optimizer so a resumed search draws what the uninterrupted one would have
        optimizer._rng = state["rng"]
    while state["generation"] < cfg.generations:
        g = state["generation"]
        t0 = time.perf_counter()
        xs = [optimizer.ask() for _ in range(optimizer.population_size)]
        results = evaluate([decode(x, cfg) for x in xs], cfg, cfg.trial_seed_base + g)
        optimizer.tell([(x, -r["score"]) for x, r in zip(xs, results, strict=True)])
        k = int(np.argmax([r["score"] for r in results]))
        row = {"generation": g, "trial_seed": cfg.trial_seed_base + g, "wall_s": round(time.perf_counter() - t0, 2)}
        row |= {f"best_{key}": round(v, 4) for key, v in results[k].items()}
        row["mean_score"] = round(float(np.mean([r["score"] for r in results])), 4)
        state["history"].append(row)
        if state["best"] is None or results[k]["score"] > state["best"][1]["score"]:
            state["best"] = (xs[k], results[k], g)
        state["generation"] = g + 1
        state["rng"] = optimizer._rng
        write_atomic(checkpoint, pickle.dumps(state))
        log(
            f"tune.gen {g} best={row['best_score']:.4f} mean={row['mean_score']:.4f} "
            f"success={row['best_success']:.3f} tts={row['best_time_to_stand_s']:.2f}s "
            f"slip={row['best_slip_m']:.3f}m limit={row['best_limit_s']:.3f}s wall={row['wall_s']:.1f}s"
        )
    # the distribution's mean is the search's estimate; scored once more on trials no generation saw
    final_seed = cfg.trial_seed_base + cfg.generations
    chosen = decode(optimizer.mean, cfg)
    final = evaluate([chosen, RiseParamSet()], cfg, final_seed)
    log(
        f"tune.final score={final[0]['score']:.4f} success={final[0]['success']:.3f} "
        f"(untuned on the same trials: {final[1]['score']:.4f}, {final[1]['success']:.3f})"
    )
    import warp as wp

    dev = wp.get_device(cfg.device)
    chosen.provenance = {
        "commit": source_commit(),
        "device": dev.name if dev.is_cuda else f"cpu ({platform.processor() or platform.machine()})",
        "date": time.strftime("%Y-%m-%d"),
        "generations": cfg.generations,
        "population": cfg.population,
        "trials": cfg.trials,
        "trial_seeds": [cfg.trial_seed_base, final_seed],
        "params": list(cfg.params),
        "features": list(cfg.features),
        "score": round(final[0]["score"], 4),
        "success_within_10s": round(final[0]["success"], 4),
        "untuned_score": round(final[1]["score"], 4),
        "untuned_success_within_10s": round(final[1]["success"], 4),
    }
    write_atomic(out, chosen.to_toml().encode())
    return chosen
