"""Throughput of crowds that fall and stand up: character-steps per second versus crowd size, against MuJoCo.

    python benchmarks/throughput.py --device cpu --counts 1,16,64 --out benchmarks/results/throughput_cpu.json
    python benchmarks/throughput.py --device cuda --out benchmarks/results/throughput_cuda.json

For every character count and layout (``shared``: one world with character-character contact; ``separate``: one
world per character) the same crowd is stepped twice: physics only (``CrowdBuilder(rise=False)``: PD servos,
standing balance and the fall/rest state machine) and physics + rise controller (``rise=True``). The crowd is a
grid, 1.5 m apart, 16 body types (1.5-1.95 m, 50-100 kg); every other character spawns crouched or folded
forward with its hands reaching to the ground (``scene.crouch_pose``, in the rise's phase 1, which stands it up
in ~2 s), a blast at 0.4 s knocks over the middle of the crowd and a push on every chest at 2.2 s knocks over
whoever stands. Without the rise controller the crouched characters collapse at the start. The timed window
follows a few warm-up frames (compile, CUDA graph capture) and must contain falls (every row) and rises (rise
rows); the program exits nonzero otherwise.

Per row: character-steps/s, real-time factor, ms per solver step, the controller's share of the step, build +
finalize time, peak host and GPU memory, how many characters fell / stood up in the window. The controller
share is measured per kernel on a few frames spread over the window that run without graph capture and are
left out of the timing: CUDA activity timing (``wp.timing_begin``) on GPUs, the wall time of each (synchronous)
kernel launch on the CPU; it is the ``update_characters`` kernel's time per step over the timed ms per step.

The MuJoCo peer steps N independent copies of the same humanoid (``crowdrise.mjcf.humanoid_mjcf``: same bodies,
masses, inertias, joints, limits, PD gains and dt) with ``mujoco.rollout`` on all host threads, from tilted
starts that fall onto the floor with the servos holding the rest pose (``engine: mujoco``).

Prints flat ``name.metric value`` lines (and ``ratio.<layout>.<count>``: crowdrise with the rise controller over
MuJoCo), writes a JSON file and a log-log scaling plot beside it.
"""

from __future__ import annotations

import argparse
import collections
import copy
import gc
import json
import math
import os
import platform
import re
import resource
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

import crowdrise as cr
from crowdrise.kernels.phases import in_rise, on_feet
from crowdrise.trials import crouch_pose

RESULTS = Path(__file__).resolve().parent / "results"
DEFAULT_COUNTS = {"cpu": "1,16,64", "cuda": "1,16,64,256,1024,4096,8192"}
SPACING = 1.5
"""Grid spacing [m]: a falling body reaches its neighbours (character-character contact in the shared world)."""
BODY_TYPES = 16
"""Distinct morphologies in the crowd (the builder builds each once; see ``measure_build`` for all-distinct)."""
BLAST_TIME = 0.4
PUSH_TIME = 2.2
PUSH_FORCE = 700.0
"""Chest push on every character at ``PUSH_TIME`` [N], for 0.2 s."""

FALLING = wp.constant(int(cr.RisePhase.FALLING))
QUARANTINED = int(cr.RisePhase.QUARANTINED)


# ---------------------------------------------------------------------------------------------- workload
@wp.kernel
def _track_phases(
    # State in:
    phase_in: wp.array[wp.int32],
    # Tracker (in place):
    last_phase: wp.array[wp.int32],
    seen_rising: wp.array[wp.int32],
    fell: wp.array[wp.int32],
    stood: wp.array[wp.int32],
):
    c = wp.tid()
    p = phase_in[c]
    q = last_phase[c]
    if p == FALLING and q != FALLING and q >= 0:
        fell[c] = 1
    if in_rise(p) == 1:
        seen_rising[c] = 1
    if on_feet(p) == 1 and on_feet(q) == 0 and seen_rising[c] == 1:
        stood[c] = 1
    last_phase[c] = p


class PhaseTracker:
    """Counts, on the device, the characters that entered FALLING and those that got on their feet after a rise
    phase since :meth:`start`; one small launch per frame, no host sync."""

    def __init__(self, model: cr.CrowdModel):
        n, dev = model.character_count, model.device
        self.last = wp.full(n, -1, dtype=wp.int32, device=dev)
        self.seen_rising = wp.zeros(n, dtype=wp.int32, device=dev)
        self.fell = wp.zeros(n, dtype=wp.int32, device=dev)
        self.stood = wp.zeros(n, dtype=wp.int32, device=dev)

    def update(self, sim: cr.CrowdSimulator):
        """Samples the current phases (call after every frame)."""
        wp.launch(
            _track_phases,
            dim=sim.model.character_count,
            inputs=[sim.state.phase],
            outputs=[self.last, self.seen_rising, self.fell, self.stood],
            device=sim.model.device,
        )

    start = update
    """The first sample (window start): sets the reference phases, counts nothing yet."""

    def counts(self) -> tuple[int, int]:
        """(characters that fell, characters that stood up)."""
        return int(self.fell.numpy().sum()), int(self.stood.numpy().sum())


def build_crowd(count: int, layout: str, device, *, seed: int = 0, distinct: bool = False):
    """The benchmark crowd with the rise controller on; returns (model, host seconds to add the characters,
    seconds to finalize, mask of the crouched characters)."""
    rng = np.random.default_rng(seed)
    n_types = count if distinct else min(count, BODY_TYPES)
    types = [cr.Morphology(height=rng.uniform(1.5, 1.95), mass=rng.uniform(50.0, 100.0)) for _ in range(n_types)]
    t0 = time.perf_counter()
    builder = cr.CrowdBuilder(cr.PhysicsConfig(shared_world=layout == "shared"), seed=seed, rise=True)
    cols = max(1, math.ceil(math.sqrt(count)))
    rows = math.ceil(count / cols)
    crouched = np.arange(count) % 2 == 1
    headings = rng.uniform(-math.pi, math.pi, count)
    for i in range(count):
        r, c = divmod(i, cols)
        pos = ((c - 0.5 * (cols - 1)) * SPACING, (r - 0.5 * (rows - 1)) * SPACING)
        kw = {"pose": crouch_pose(rng), "start_phase": "crawling"} if crouched[i] else {}
        builder.add_character(types[i % n_types], position=pos, heading=float(headings[i]), **kw)
    half = 0.5 * (cols - 1) * SPACING
    if count > 1:
        radius = 0.6 * half + 1.5
        builder.add_blast(center=(0.0, 0.0, 0.4), time=BLAST_TIME, magnitude=30.0, radius=radius, duration=0.15)
    builder.add_push(time=PUSH_TIME, force=(PUSH_FORCE, 0.0, 0.0), duration=0.2, character=-1, body="chest")
    t1 = time.perf_counter()
    model = builder.finalize(device=device)
    wp.synchronize_device(model.device)
    return model, t1 - t0, time.perf_counter() - t1, crouched


def physics_only(model: cr.CrowdModel, crouched: np.ndarray) -> cr.CrowdModel:
    """The same crowd with the rise controller off: a shallow copy sharing every array (the build is reused),
    ``rise_enabled`` cleared and the crouched characters starting under the standing controller instead of the
    rise's phase 1 (so they collapse). Run it before any quarantine could write into the shared arrays."""
    variant = copy.copy(model)
    variant.rise_enabled = False
    variant.initial_phase = model.initial_phase.copy()
    variant.initial_phase[crouched] = int(cr.RisePhase.STANDING)
    return variant


# ---------------------------------------------------------------------------------------------- profiling
_HASH = re.compile(r"_[0-9a-f]{8}$")


def _kernel_name(name: str) -> str:
    name = name.removeprefix("forward kernel ").removeprefix("builtin kernel ")
    name = _HASH.sub("", name.rsplit("__locals__", 1)[-1])
    return name.lstrip("_") or name


class KernelProfiler:
    """Per-kernel time of frames run without graph capture.

    CUDA: CUDA activity timing (``wp.timing_begin``: kernels, built-in kernels, memcpy, memset). CPU: Warp's CPU
    launches run synchronously on the calling thread, so ``wp.launch`` / ``wp.launch_tiled`` are wrapped with a
    wall clock for the profiled frame (work outside launches: memsets, native sorts, Python, is ``other``).
    """

    def __init__(self, device):
        self.device = wp.get_device(device)
        self.kernel_ms: dict[str, float] = collections.defaultdict(float)
        self.wall_ms = 0.0
        self.frames = 0

    def frame(self, sim: cr.CrowdSimulator):
        """Runs one frame of ``sim`` without graph capture and adds its kernel times."""
        use_graph, sim.use_graph = sim.use_graph, False
        wp.synchronize_device(self.device)
        try:
            if self.device.is_cuda:
                wp.timing_begin(
                    cuda_filter=wp.TIMING_KERNEL | wp.TIMING_KERNEL_BUILTIN | wp.TIMING_MEMCPY | wp.TIMING_MEMSET
                )
                t0 = time.perf_counter()
                sim.step_frame()
                results = wp.timing_end()
                self.wall_ms += 1e3 * (time.perf_counter() - t0)
                for r in results:
                    self.kernel_ms[_kernel_name(r.name)] += r.elapsed
            else:
                t0 = time.perf_counter()
                with _timed_launches(self.kernel_ms):
                    sim.step_frame()
                self.wall_ms += 1e3 * (time.perf_counter() - t0)
        finally:
            sim.use_graph = use_graph
        self.frames += 1

    def per_step(self, substeps: int) -> dict[str, float]:
        """Kernel name -> ms per solver step, largest first."""
        steps = max(1, self.frames * substeps)
        return dict(sorted(((k, v / steps) for k, v in self.kernel_ms.items()), key=lambda kv: -kv[1]))


class _timed_launches:
    """Context manager: wall time of every ``wp.launch`` / ``wp.launch_tiled`` by kernel name [ms] (CPU)."""

    def __init__(self, acc: dict[str, float]):
        self.acc = acc
        self.saved = None

    def _wrap(self, fn):
        acc = self.acc

        def timed(kernel, *args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(kernel, *args, **kwargs)
            finally:
                acc[_kernel_name(getattr(kernel, "key", str(kernel)))] += 1e3 * (time.perf_counter() - t0)

        return timed

    def __enter__(self):
        self.saved = (wp.launch, wp.launch_tiled)
        wp.launch, wp.launch_tiled = self._wrap(wp.launch), self._wrap(wp.launch_tiled)
        return self

    def __exit__(self, *exc):
        wp.launch, wp.launch_tiled = self.saved


# ---------------------------------------------------------------------------------------------- memory
def host_memory_mb() -> tuple[float, float]:
    """(peak RSS of this process so far, current RSS) [MiB]."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    current = float("nan")
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    current = float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return peak, current


def gpu_memory_mb(device) -> tuple[float | None, float | None]:
    """(memory-pool bytes in use now, the pool's high-water mark since the process started) [MiB]; None on CPU."""
    device = wp.get_device(device)
    if not device.is_cuda or not wp.is_mempool_enabled(device):
        return None, None
    return wp.get_mempool_used_mem_current(device) / 2**20, wp.get_mempool_used_mem_high(device) / 2**20


def device_name(device) -> str:
    """The CUDA device's name, or the CPU model from /proc/cpuinfo."""
    device = wp.get_device(device)
    if device.is_cuda:
        return device.name
    return f"{cpu_name()} ({len(os.sched_getaffinity(0))} cores)"


def source_info() -> dict:
    """Where crowdrise was imported from and, in a git checkout, its commit and uncommitted files."""
    import subprocess

    import crowdrise.kernels

    root = Path(cr.__file__).resolve().parent.parent
    info = {"crowdrise": str(Path(cr.__file__).parent), "kernels": str(Path(crowdrise.kernels.__file__).parent)}

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True, text=True).stdout

    try:
        info["commit"] = git("rev-parse", "HEAD").strip()
        info["uncommitted"] = [line[3:] for line in git("status", "--porcelain").splitlines()]
    except (OSError, subprocess.CalledProcessError):
        pass
    return info


def _cache_entries() -> int:
    try:
        return len(os.listdir(wp.config.kernel_cache_dir))
    except (OSError, TypeError):
        return -1


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


# ---------------------------------------------------------------------------------------------- crowdrise rows
def run_crowdrise(model: cr.CrowdModel, *, warmup: int, frames: int, profile_frames: int) -> dict:
    """Steps ``model`` for ``warmup`` untimed frames, then ``frames`` frames of which ``profile_frames`` (spread
    evenly) run ungraphed under the kernel profiler and are left out of the timing."""
    dev = model.device
    cfg = model.physics_config
    t0 = time.perf_counter()
    sim = cr.CrowdSimulator(model)
    wp.synchronize_device(dev)
    sim_init_s = time.perf_counter() - t0
    first_frame_s = None
    t0 = time.perf_counter()
    for f in range(warmup):
        sim.step_frame()
        if f == 0:
            wp.synchronize_device(dev)
            first_frame_s = time.perf_counter() - t0
    wp.synchronize_device(dev)
    warmup_s = time.perf_counter() - t0

    tracker = PhaseTracker(model)
    tracker.start(sim)
    profiler = KernelProfiler(dev)
    every = max(1, frames // max(1, profile_frames)) if profile_frames > 0 else 0
    wall = 0.0
    timed = 0
    wp.synchronize_device(dev)
    t0 = time.perf_counter()
    for f in range(frames):
        if every and f % every == every // 2 and profiler.frames < profile_frames:
            wp.synchronize_device(dev)
            wall += time.perf_counter() - t0
            profiler.frame(sim)
            tracker.update(sim)
            wp.synchronize_device(dev)
            t0 = time.perf_counter()
            continue
        sim.step_frame()
        tracker.update(sim)
        timed += 1
    wp.synchronize_device(dev)
    wall += time.perf_counter() - t0

    n = model.character_count
    steps = timed * cfg.substeps
    fell, stood = tracker.counts()
    phases = sim.phases()
    body_q = sim.body_transforms()
    quarantined = int((phases == QUARANTINED).sum())
    kernels = profiler.per_step(cfg.substeps)
    ctrl_ms = sum(v for k, v in kernels.items() if k.endswith("update_characters"))
    ms_per_step = 1e3 * wall / max(1, steps)
    kernel_total = sum(kernels.values())
    prof_wall_step = profiler.wall_ms / max(1, profiler.frames * cfg.substeps)
    host_peak, host_now = host_memory_mb()
    gpu_now, gpu_high = gpu_memory_mb(dev)
    row = {
        "engine": "crowdrise",
        "solver": cfg.solver,
        "character_count": n,
        "controller": bool(model.rise_enabled),
        "dt": cfg.dt,
        "substeps": cfg.substeps,
        "frames_timed": timed,
        "simulated_s": timed / cfg.fps,
        "window_s": [warmup / cfg.fps, (warmup + frames) / cfg.fps],
        "wall_s": wall,
        "char_steps_per_s": n * steps / wall,
        "realtime_factor": timed / cfg.fps / wall,
        "ms_per_step": ms_per_step,
        "controller_ms_per_step": ctrl_ms,
        "controller_share": ctrl_ms / ms_per_step if profiler.frames else None,
        "controller_share_of_kernels": ctrl_ms / kernel_total if kernel_total > 0 else None,
        "profiled_frames": profiler.frames,
        "profile_wall_ms_per_step": prof_wall_step,
        "profile_other_ms_per_step": prof_wall_step - kernel_total,
        "kernel_total_ms_per_step": kernel_total,
        "kernels_ms_per_step": {k: round(v, 5) for k, v in kernels.items()},
        "sim_init_s": sim_init_s,
        "first_frame_s": first_frame_s,
        "warmup_s": warmup_s,
        "host_rss_peak_mb": host_peak,
        "host_rss_mb": host_now,
        "gpu_mem_mb": gpu_now,
        "gpu_mem_high_mb": gpu_high,
        "fell": fell,
        "stood": stood,
        "quarantined": quarantined,
        "finite": bool(np.isfinite(body_q[phases != QUARANTINED]).all()),
        "load_avg_1min": os.getloadavg()[0],
    }
    # the workload: falls in every row (the push at 2.2 s reaches even a lone character), rises in rise rows
    # (every other character starts crouched, so a crowd of one has no rise)
    ok = row["finite"] and quarantined == 0 and fell >= 1 and (not row["controller"] or n < 2 or stood >= 1)
    row["workload_ok"] = bool(ok)
    del sim
    return row


def measure_build(count: int, layout: str, device, *, distinct: bool) -> dict:
    """Build + finalize (and simulator set-up) time of the benchmark crowd without stepping it."""
    model, build_s, finalize_s, _ = build_crowd(count, layout, device, distinct=distinct)
    t0 = time.perf_counter()
    sim = cr.CrowdSimulator(model)
    wp.synchronize_device(model.device)
    sim_init_s = time.perf_counter() - t0
    del sim, model
    gc.collect()
    return {
        "character_count": count,
        "layout": layout,
        "body_types": count if distinct else BODY_TYPES,
        "build_s": build_s,
        "finalize_s": finalize_s,
        "build_finalize_s": build_s + finalize_s,
        "sim_init_s": sim_init_s,
    }


# ---------------------------------------------------------------------------------------------- MuJoCo peer
def mujoco_initial_states(m, count: int, seed: int) -> np.ndarray:
    """``count`` full-physics states of the humanoid at rest pose, tilted 20-34 deg in a random direction about
    a point between its feet and lifted just clear of the floor (64 distinct starts, tiled)."""
    import mujoco

    rng = np.random.default_rng(seed)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(m)
    hip = float(m.body_pos[1][2])
    states = []
    for _ in range(min(count, 64)):
        mujoco.mj_resetData(m, d)
        heading = rng.uniform(-math.pi, math.pi)
        direction = rng.uniform(-math.pi, math.pi)
        tilt = rng.uniform(0.35, 0.6)
        axis = np.array([-math.sin(direction), math.cos(direction), 0.0])
        q_tilt = np.concatenate([[math.cos(tilt / 2)], math.sin(tilt / 2) * axis])
        q_head = np.array([math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2)])
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, q_tilt, q_head)
        pos = np.empty(3)
        mujoco.mju_rotVecQuat(pos, np.array([0.0, 0.0, hip]), q_tilt)
        d.qpos[0:3] = pos
        d.qpos[3:7] = quat
        mujoco.mj_forward(m, d)
        depth = max([0.0] + [-float(d.contact.dist[i]) for i in range(d.ncon)])
        d.qpos[2] += depth + 0.01
        mujoco.mj_forward(m, d)
        state = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, state, spec)
        states.append(state)
    states = np.array(states)
    return states[np.arange(count) % len(states)]


def run_mujoco(count: int, *, seconds: float, seed: int, threads: int) -> dict:
    """N independent humanoids stepped with ``mujoco.rollout`` on ``threads`` host threads (one trajectory per
    copy, in batches that keep the state output under ~64 MB)."""
    import mujoco
    from mujoco import rollout

    from crowdrise.mjcf import humanoid_mjcf

    t0 = time.perf_counter()
    m = mujoco.MjModel.from_xml_string(humanoid_mjcf(physics=cr.PhysicsConfig(shared_world=False)))
    datas = [mujoco.MjData(m) for _ in range(threads)]
    init = mujoco_initial_states(m, count, seed)
    build_s = time.perf_counter() - t0
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(m, spec)
    nstep = max(1, round(seconds / m.opt.timestep))
    batch = max(threads, int(64e6 // (nstep * nstate * 8)))
    batch = min(batch, count)
    state = np.empty((batch, nstep, nstate))
    sens = np.empty((batch, nstep, 0))
    final = np.empty((count, nstate))
    with rollout.Rollout(nthread=threads if threads > 1 else 0) as pool:
        # no control array: every thread's MjData keeps ctrl = 0, the servos hold the rest pose
        pool.rollout(m, datas, init[: min(count, threads)], nstep=10)  # warm-up
        wall = 0.0
        for b0 in range(0, count, batch):
            k = min(batch, count - b0)
            args = (m, datas, np.ascontiguousarray(init[b0 : b0 + k]))
            t0 = time.perf_counter()
            if k == batch:
                pool.rollout(*args, nstep=nstep, state=state, sensordata=sens)
                final[b0 : b0 + k] = state[:, -1]
            else:
                out, _ = pool.rollout(*args, nstep=nstep)
                final[b0 : b0 + k] = out[:, -1]
            wall += time.perf_counter() - t0
    d = mujoco.MjData(m)
    pelvis = np.empty(count)
    contacts = []
    for i in range(count):
        mujoco.mj_setState(m, d, final[i], spec)
        pelvis[i] = d.qpos[2]
        if i < 32:
            mujoco.mj_forward(m, d)
            contacts.append(d.ncon)
    hip = float(m.body_pos[1][2])
    fell = int((pelvis < 0.5 * hip).sum())
    host_peak, host_now = host_memory_mb()
    finite = bool(np.isfinite(final).all())
    return {
        "engine": "mujoco",
        "solver": f"MuJoCo {mujoco.__version__} C, mujoco.rollout, default options (Euler, Newton, pyramidal)",
        "layout": "separate",
        "character_count": count,
        "controller": False,
        "dt": float(m.opt.timestep),
        "threads": threads,
        "simulated_s": nstep * float(m.opt.timestep),
        "wall_s": wall,
        "char_steps_per_s": count * nstep / wall,
        "realtime_factor": nstep * float(m.opt.timestep) / wall,
        "ms_per_step": 1e3 * wall / nstep,
        "build_s": build_s,
        "host_rss_peak_mb": host_peak,
        "host_rss_mb": host_now,
        "fell": fell,
        "stood": 0,
        "contacts_mean": float(np.mean(contacts)),
        "finite": finite,
        "load_avg_1min": os.getloadavg()[0],
        "workload_ok": bool(finite and fell >= max(1, count // 2) and np.mean(contacts) > 0),
    }


# ---------------------------------------------------------------------------------------------- output
def ratios(rows: list[dict]) -> dict[str, float]:
    """crowdrise char-steps/s over MuJoCo's at the same count: ``<layout>.<count>`` with the rise controller,
    ``physics.<layout>.<count>`` without."""
    peer = {r["character_count"]: r["char_steps_per_s"] for r in rows if r["engine"] == "mujoco"}
    out = {}
    for r in rows:
        if r["engine"] == "crowdrise" and r["character_count"] in peer and "char_steps_per_s" in r:
            key = f"{r['layout']}.{r['character_count']}"
            out[key if r["controller"] else f"physics.{key}"] = r["char_steps_per_s"] / peer[r["character_count"]]
    return out


def write_plot(result: dict, path: Path):
    """Log-log char-steps/s versus character count, one line per (engine, layout, controller)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = collections.defaultdict(list)
    for r in result["rows"]:
        if "char_steps_per_s" in r:
            lines[(r["engine"], r["layout"], r["controller"])].append((r["character_count"], r["char_steps_per_s"]))
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    style = {("crowdrise", "shared"): "C0", ("crowdrise", "separate"): "C1", ("mujoco", "separate"): "C2"}
    for (engine, layout, ctrl), pts in sorted(lines.items()):
        pts.sort()
        x, y = zip(*pts, strict=True)
        label = f"{engine} {layout}" + (", + rise controller" if ctrl else ", physics only")
        if engine == "mujoco":
            label = f"MuJoCo C rollout, {result.get('mujoco_threads', '?')} threads (separate)"
        ax.plot(x, y, "o-" if ctrl or engine == "mujoco" else "s--", color=style[(engine, layout)], label=label)
    counts = sorted({r["character_count"] for r in result["rows"]})
    if counts:
        fps = 1.0 / result["dt"]
        ax.plot(counts, [c * fps for c in counts], ":", color="grey", label=f"real time (N x {fps:.0f} steps/s)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("characters")
    ax.set_ylabel("character-steps / s")
    ax.set_title(f"crowdrise throughput, dt = 1/{1.0 / result['dt']:.0f} s: {result['device']}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _print_row(r: dict):
    tag = f"{r['engine']}.{r['layout']}.{'controller' if r['controller'] else 'physics'}.n{r['character_count']}"
    for k, v in r.items():
        if isinstance(v, bool) or isinstance(v, int):
            print(f"{tag}.{k} {int(v)}")
        elif isinstance(v, float):
            print(f"{tag}.{k} {v:.5g}")
        elif k == "error":
            print(f"{tag}.error {v}")
    sys.stdout.flush()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--counts", default=None, help="character counts (default: 1,16,64 on cpu; to 8192 on cuda)")
    ap.add_argument("--layouts", default="shared,separate")
    ap.add_argument("--controller", choices=("both", "on", "off"), default="both", help="rise controller rows")
    ap.add_argument("--engines", default="crowdrise,mujoco")
    ap.add_argument("--seconds", type=float, default=2.5, help="timed window, simulated [s] (events at 0.4, 2.2 s)")
    ap.add_argument("--warmup-frames", type=int, default=6, help="untimed frames first (compile, graph capture)")
    ap.add_argument("--profile-frames", type=int, default=6, help="ungraphed, per-kernel-timed frames per row")
    ap.add_argument("--build-count", type=int, default=1024, help="also time build + finalize alone (0: skip)")
    ap.add_argument("--mujoco-threads", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="JSON path (default: benchmarks/results/throughput_<device>.json)")
    ap.add_argument("--plot", default=None, help="PNG path (default: the JSON path with .png)")
    args = ap.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    dev = wp.get_device(args.device)
    kind = "cuda" if dev.is_cuda else "cpu"
    counts = [int(c) for c in (args.counts or DEFAULT_COUNTS[kind]).split(",")]
    layouts = args.layouts.split(",")
    engines = args.engines.split(",")
    for layout in layouts:
        if layout not in ("shared", "separate"):
            ap.error(f"unknown layout {layout!r}")
    out = Path(args.out) if args.out else RESULTS / f"throughput_{kind}.json"
    plot = Path(args.plot) if args.plot else out.with_suffix(".png")
    fps = cr.PhysicsConfig().fps
    warmup = max(1, args.warmup_frames)
    frames = max(1, round(args.seconds * fps))
    if (warmup + frames) / fps < PUSH_TIME + 0.3:
        print(f"# warning: the window ends before the push at {PUSH_TIME} s has knocked anyone over", flush=True)
    import mujoco
    import newton

    result = {
        "benchmark": "throughput",
        "device": device_name(dev),
        "host_cpu": f"{cpu_name()} ({len(os.sched_getaffinity(0))} cores)",
        "date": time.strftime("%Y-%m-%d"),
        "warp": wp.__version__,
        "newton": newton.__version__,
        "mujoco": mujoco.__version__,
        "dt": cr.PhysicsConfig().dt,
        "fps": fps,
        "substeps": cr.PhysicsConfig().substeps,
        "seconds": args.seconds,
        "warmup_frames": warmup,
        "mujoco_threads": args.mujoco_threads,
        "kernel_cache_dir": wp.config.kernel_cache_dir,
        "source": source_info(),
        "workload": (
            f"grid {SPACING} m apart, {BODY_TYPES} body types, every other character crouched in rise phase 1; blast "
            f"at {BLAST_TIME} s on the middle of the crowd, {PUSH_FORCE:.0f} N chest push on all at {PUSH_TIME} s; "
            "physics-only rows: same crowd, crouched ones start under the standing controller"
        ),
        "rows": [],
    }
    rows = result["rows"]
    cache_before = _cache_entries()
    cold = None
    t_start = time.perf_counter()
    for n in counts:
        if "crowdrise" not in engines:
            break
        for layout in layouts:
            try:
                model, build_s, finalize_s, crouched = build_crowd(n, layout, dev, seed=args.seed)
            except Exception as e:  # a size that cannot be built here is a result too
                rows.append({"engine": "crowdrise", "layout": layout, "character_count": n, "controller": True})
                rows[-1]["error"] = f"{type(e).__name__}: {e}"
                _print_row(rows[-1])
                continue
            variants = {"off": [False], "on": [True], "both": [False, True]}[args.controller]
            for ctrl in variants:
                if ctrl is True and any(r.get("quarantined") for r in rows[-1:] if r["character_count"] == n):
                    # a quarantine wrote into the shared model arrays: rebuild for the controller row
                    model, build_s, finalize_s, crouched = build_crowd(n, layout, dev, seed=args.seed)
                variant = model if ctrl else physics_only(model, crouched)
                row = {"layout": layout}
                try:
                    row |= run_crowdrise(variant, warmup=warmup, frames=frames, profile_frames=args.profile_frames)
                except Exception as e:
                    row |= {"engine": "crowdrise", "character_count": n, "controller": ctrl, "dt": variant.dt}
                    row["error"] = f"{type(e).__name__}: {e}"
                    row["workload_ok"] = False
                row |= {"build_s": build_s, "finalize_s": finalize_s, "build_finalize_s": build_s + finalize_s}
                if cold is None and row.get("first_frame_s") is not None:
                    cold = row["first_frame_s"]
                rows.append(row)
                _print_row(row)
                del variant
                gc.collect()
            del model
            gc.collect()
    result["cold_first_frame_s"] = cold
    # modules compiled by this run (0: every kernel came from the cache, so the first frame only loaded them)
    result["kernel_cache_new_entries"] = _cache_entries() - cache_before
    if "mujoco" in engines:
        for n in counts:
            row = run_mujoco(n, seconds=args.seconds, seed=args.seed, threads=args.mujoco_threads)
            rows.append(row)
            _print_row(row)
    result["build"] = []
    if args.build_count > 0 and "crowdrise" in engines:
        for distinct in (False, True):
            b = measure_build(args.build_count, layouts[0], dev, distinct=distinct)
            result["build"].append(b)
            tag = f"build.{b['layout']}.n{b['character_count']}.types{b['body_types']}"
            for k in ("build_s", "finalize_s", "build_finalize_s", "sim_init_s"):
                print(f"{tag}.{k} {b[k]:.4g}")
    result["ratios"] = ratios(rows)
    for k, v in result["ratios"].items():
        print(f"ratio.{k} {v:.4g}")
    print(f"cold_first_frame_s {cold if cold is not None else float('nan'):.4g}")
    result["total_wall_s"] = time.perf_counter() - t_start
    print(f"total_wall_s {result['total_wall_s']:.4g}")
    bad = [r for r in rows if not r.get("workload_ok", False)]
    result["valid"] = not bad
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w") as f:
        json.dump(result, f, indent=2)
    write_plot(result, plot)
    print(f"# wrote {out} and {plot}")
    if bad:
        for r in bad:
            print(
                f"# WORKLOAD FAILED: {r['engine']} {r.get('layout')} n={r['character_count']} "
                f"controller={r['controller']}: fell={r.get('fell')} stood={r.get('stood')} "
                f"quarantined={r.get('quarantined')} finite={r.get('finite')} {r.get('error', '')}",
                file=sys.stderr,
            )
        sys.exit(1)


if __name__ == "__main__":
    main()
