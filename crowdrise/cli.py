"""Command line: ``crowdrise run | scenes | validate``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .scene import SceneError, build_scene, load_scene, scene_names

__all__ = ["main"]

_EPILOG = """\
examples:
  crowdrise run                              run the default plaza scene, outputs in runs/plaza/
  crowdrise run stadium --device cuda        a packaged scene on the GPU
  crowdrise run my_scene.toml --out out/     a scene file of your own
  crowdrise run plaza --characters 8 --seconds 2 --no-preview
  crowdrise run --resume runs/plaza          continue a run that was stopped or killed, from its last checkpoint
  crowdrise scenes                           list the packaged scenes
  crowdrise validate my_scene.toml           check a scene file without running it

Copy a packaged scene (crowdrise/scenes/*.toml, every key commented) to start your own.
"""


DEFAULT_CHECKPOINT_EVERY = 5.0
"""Simulated seconds between two checkpoints of ``crowdrise run`` (``--checkpoint-every``)."""


class CliError(Exception):
    """A user-facing error: printed as ``crowdrise: error: <message>``, exit code 2."""


class _StopRequest:
    """SIGINT / SIGTERM during a run: the first signal asks the frame loop to stop and write what it has (a valid
    USD of the frames so far, metrics, preview, and a checkpoint to resume from); a second one interrupts at once
    (outputs in progress discarded; the last periodic checkpoint stays)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None
        self._previous: dict = {}

    def _handler(self, signum, frame):
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum)

    def __enter__(self) -> _StopRequest:
        for sig in self.SIGNALS:
            try:
                self._previous[sig] = signal.signal(sig, self._handler)
            except ValueError:  # not the main thread (e.g. main() called from a worker): keep the defaults
                pass
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="crowdrise",
        description="Simulate crowds of physically simulated humanoids that fall (pushes, trips, blasts), come to "
        "rest and get back up with their own joint torques, and export USD, preview images/video and per-character "
        "metrics.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    run = sub.add_parser(
        "run",
        help="simulate a scene and write its outputs",
        description="Simulate a scene (a packaged scene name or a TOML file; default: plaza) and write crowd.usd, "
        "preview PNG/MP4, metrics.json/.csv and plots into the output directory.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("scene", nargs="?", help="packaged scene name or .toml file (default: plaza)")
    run.add_argument("--out", metavar="DIR", help="output directory (default: runs/<scene>)")
    run.add_argument("--device", help="Warp device: cpu, cuda, cuda:N (default: cpu)")
    run.add_argument("--characters", type=int, metavar="N", help="override the scene's character count")
    run.add_argument("--seconds", type=float, metavar="T", help="override the simulated duration [s]")
    run.add_argument("--seed", type=int, metavar="S", help="override the scene's seed")
    run.add_argument("--solver", metavar="NAME", help="override the physics solver (xpbd, mujoco)")
    run.add_argument("--usd-layout", choices=("skel", "rigid"), help="USD layout (default: the scene's)")
    run.add_argument("--no-preview", action="store_true", help="skip the preview rendering")
    run.add_argument("--no-usd", action="store_true", help="skip the USD export")
    run.add_argument(
        "--deterministic",
        action="store_true",
        help="bit-identical reruns on the same GPU model (ordered contact and solver accumulation; slower)",
    )
    run.add_argument(
        "--checkpoint-every",
        type=float,
        metavar="SECONDS",
        help=f"checkpoint the run every SECONDS of simulated time into DIR/checkpoint/ (default: "
        f"{DEFAULT_CHECKPOINT_EVERY:g}; 0: never); removed when the run completes",
    )
    run.add_argument(
        "--resume",
        metavar="DIR",
        help="continue the run in output directory DIR from its last checkpoint, with the settings it started with "
        "(only --device and --checkpoint-every may be given); on the CPU the outputs are bit-identical to an "
        "uninterrupted run's",
    )
    sub.add_parser("scenes", help="list the packaged scenes", description="List the packaged scenes.")
    val = sub.add_parser(
        "validate",
        help="validate a scene file and print a summary",
        description="Validate a scene file (or packaged scene name); exit code 2 on error.",
    )
    val.add_argument("file", help="scene .toml file or packaged scene name")
    _add_tune_parser(sub)
    return p


def _add_tune_parser(sub):
    from .tune import DEFAULT_TUNED, TuneConfig

    d = TuneConfig()
    t = sub.add_parser(
        "tune",
        help="search the rise parameters on fallen trials (CMA-ES; GPU)",
        description="Population search (CMA-ES) over rise parameters, each a base value plus a linear term in the "
        "body's normalised features, on fresh fallen trials with the scenes' body proportions every generation. "
        'Writes a parameter file (TOML with provenance) a scene names with rise_params = "FILE".',
    )
    t.add_argument("--out", required=True, metavar="FILE", help="parameter file to write")
    t.add_argument("--params", default=",".join(DEFAULT_TUNED), help="comma-separated rise parameters to search")
    t.add_argument("--features", default=",".join(d.features), help="body features the parameters depend on ('' none)")
    t.add_argument("--population", type=int, default=d.population, help=f"candidates per generation ({d.population})")
    t.add_argument("--trials", type=int, default=d.trials, help=f"trials per candidate ({d.trials})")
    t.add_argument("--generations", type=int, default=d.generations, help=f"generations ({d.generations})")
    t.add_argument("--seconds", type=float, default=d.seconds, help=f"most sim time per generation ({d.seconds})")
    t.add_argument("--seed", type=int, default=d.seed, help="optimizer seed")
    t.add_argument("--device", default=d.device, help=f"Warp device ({d.device})")
    t.add_argument("--checkpoint", metavar="FILE", help="checkpoint file (default: OUT.ckpt)")
    t.add_argument("--resume", action="store_true", help="continue from the checkpoint")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``crowdrise`` command; returns the exit code."""
    import warp as wp

    wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)  # no init banner / module load lines
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "scenes":
            return _cmd_scenes()
        if args.command == "validate":
            return _cmd_validate(args)
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "tune":
            return _cmd_tune(args)
        parser.print_help()
        return 2
    except (CliError, SceneError) as e:
        print(f"crowdrise: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ncrowdrise: interrupted", file=sys.stderr)
        return 130


def _cmd_tune(args) -> int:
    from .tune import TuneConfig, tune

    cfg = TuneConfig(
        params=tuple(p for p in args.params.split(",") if p),
        features=tuple(f for f in args.features.split(",") if f),
        population=args.population,
        trials=args.trials,
        generations=args.generations,
        seconds=args.seconds,
        seed=args.seed,
        device=args.device,
    )
    try:
        cfg.validate()
        _check_device(args.device)
        tune(cfg, args.out, checkpoint=args.checkpoint, resume=args.resume, log=lambda s: print(s, flush=True))
    except (ValueError, FileNotFoundError) as e:
        raise CliError(str(e)) from e
    print(f"wrote {args.out}")
    return 0


# ---------------------------------------------------------------------------------------------- scenes / validate
def _cmd_scenes() -> int:
    names = scene_names()
    width = max(len(n) for n in names)
    for n in names:
        s = load_scene(n)
        print(f"{n:<{width}}  {s.description}")
    return 0


def _scene_summary(s) -> str:
    ch = s.characters
    lines = [
        f"scene        {s.name}: {s.description}" if s.description else f"scene        {s.name}",
        f"file         {s.path}",
        f"duration     {s.duration:g} s at {s.physics.fps:g} fps, {s.physics.substeps} substeps, solver "
        f"{s.physics.solver}",
        f"characters   {ch.count} ({ch.layout}), height {ch.height[0]:g}–{ch.height[1]:g} m, mass "
        f"{ch.mass[0]:g}–{ch.mass[1]:g} kg, {ch.fallen_fraction:.0%} dropped, rise {'on' if ch.rise else 'off'}",
        f"events       {len(s.events)}"
        + ("" if not s.events else ": " + ", ".join(f"{e.kind} at {e.time:g} s" for e in s.events)),
    ]
    return "\n".join(lines)


def _cmd_validate(args) -> int:
    s = load_scene(args.file)
    print(f"{args.file}: valid")
    print(_scene_summary(s))
    return 0


# ---------------------------------------------------------------------------------------------- run
def _check_out_dir(out: Path):
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CliError(f"cannot create output directory {out}: {e.strerror or e}") from None
    probe = out / f".crowdrise-write-test-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise CliError(f"output directory {out} is not writable: {e.strerror or e}") from None


def _check_device(name: str):
    import warp as wp

    try:
        return wp.get_device(name)
    except Exception as e:
        available = ", ".join(str(d) for d in wp.get_devices())
        raise CliError(f"device {name!r} is not available ({e}); available devices: {available}") from None


def _on_feet_lut() -> np.ndarray:
    """Phase value -> 1 if a character in that :class:`~crowdrise.model.RisePhase` is on its feet."""
    from .model import RisePhase, phase_group

    lut = np.zeros(max(int(p) for p in RisePhase) + 1, dtype=np.int64)
    for p in RisePhase:
        lut[int(p)] = phase_group(p) == int(RisePhase.STANDING)
    return lut


def _eta(seconds: float) -> str:
    s = max(0, round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _progress(sim, stepped: int, frames_done: int, frames: int, t0: float, total_s: float, on_feet: np.ndarray):
    """One progress line: simulated time, share done, speed (``stepped`` frames by this process), time left."""
    from .model import RisePhase

    ph = np.clip(sim.phases().astype(np.int64), 0, len(on_feet) - 1)
    wall = time.perf_counter() - t0
    fps = stepped / wall if wall > 0 else 0.0
    standing = int(on_feet[ph].sum())
    quarantined = int((ph == int(RisePhase.QUARANTINED)).sum())
    down = len(ph) - standing - quarantined - int((ph == int(RisePhase.NONE)).sum())
    # the first frame loads the kernels: no estimate from it
    left = f"  ETA {_eta((frames - frames_done) / fps)}" if stepped > 1 and frames_done < frames else ""
    msg = (
        f"\r  t = {sim.time:6.2f} / {total_s:.2f} s  {100 * frames_done / frames:5.1f}%  {fps:6.1f} frames/s{left}  "
        f"standing {standing:>5}  down {down:>5}"
    )
    if quarantined:
        msg += f"  quarantined {quarantined}"
    sys.stderr.write(msg + "  ")
    sys.stderr.flush()


def _process_age() -> float | None:
    """Seconds since this process started (interpreter start-up and imports before :func:`main`), Linux only."""
    try:
        with open("/proc/self/stat", encoding="ascii") as f:
            start_ticks = float(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime", encoding="ascii") as f:
            uptime = float(f.read().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return None


class _Stopwatch:
    """Wall time per stage of a run [s] (a stage entered several times adds up)."""

    def __init__(self):
        self.stages: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.stages[name] = self.stages.get(name, 0.0) + time.perf_counter() - t0

    def timed_sink(self, name: str, sink):
        """A recorder sink that hands chunks to ``sink`` and books the time under ``name``."""

        def write(frames, body_q, phase):
            with self.stage(name):
                sink.write_chunk(frames, body_q, phase)

        return write


def _resume_checkpoint(args):
    """Opens the checkpoint of ``--resume DIR``, checks it against the code and fills ``args`` with the run's
    settings."""
    from .checkpoint import CheckpointError, RunCheckpoint

    own = {
        "SCENE": args.scene,
        "--out": args.out,
        "--characters": args.characters,
        "--seconds": args.seconds,
        "--seed": args.seed,
        "--solver": args.solver,
        "--usd-layout": args.usd_layout,
        "--no-preview": args.no_preview or None,
        "--no-usd": args.no_usd or None,
        "--deterministic": args.deterministic or None,
    }
    given = [k for k, v in own.items() if v is not None]
    if given:
        raise CliError(
            f"--resume continues a run with the settings it started with; drop {', '.join(given)} (only --device "
            "and --checkpoint-every may be given with --resume)"
        )
    try:
        ckpt = RunCheckpoint.open(args.resume)
        ckpt.check_code()
    except CheckpointError as e:
        raise CliError(str(e)) from None
    st = ckpt.settings
    for key in ("scene", "characters", "seconds", "seed", "solver", "usd_layout", "no_preview", "no_usd"):
        setattr(args, key, st[key])
    args.deterministic = bool(st.get("deterministic", False))
    if args.device is not None and args.device != st["device"]:
        print(
            f"crowdrise: note: the run started on {st['device']}; continuing it on {args.device} gives results that "
            f"differ from an uninterrupted run on {st['device']}",
            file=sys.stderr,
        )
    args.device = args.device or st["device"]
    if args.checkpoint_every is None:
        args.checkpoint_every = st["checkpoint_every"]
    return ckpt


def _resume_scene(ckpt):
    """The scene of the run being resumed: its file (a copy of the file as it was when the run started if the file
    is gone)."""
    name = ckpt.settings["scene"]
    text = ckpt.scene_text()
    if text is not None and not os.path.isfile(name):
        import tomllib

        from .scene import parse_scene

        file = ckpt.manifest["scene"]["file"]
        print(f"crowdrise: note: {name} is gone; using the copy the checkpoint keeps", file=sys.stderr)
        scene = parse_scene(tomllib.loads(text), file, Path(file).stem)
    else:
        scene = load_scene(name)
    return scene


def _cmd_run(args) -> int:
    # ---- every check before the long work
    ckpt = _resume_checkpoint(args) if args.resume is not None else None
    scene = _resume_scene(ckpt) if ckpt is not None else load_scene(args.scene or "plaza")
    if args.deterministic:
        scene = dataclasses.replace(scene, physics=dataclasses.replace(scene.physics, deterministic=True))
    if ckpt is not None:  # the scene as the run was started: flags included
        from .checkpoint import CheckpointError

        try:
            ckpt.check_scene(scene)
        except CheckpointError as e:
            raise CliError(str(e)) from None
    every = DEFAULT_CHECKPOINT_EVERY if args.checkpoint_every is None else args.checkpoint_every
    if not (math.isfinite(every) and every >= 0):
        raise CliError(f"--checkpoint-every {every:g}: expected a number of seconds >= 0 (0: no checkpoints)")
    if args.characters is not None and not 1 <= args.characters <= 100_000:
        raise CliError(f"--characters {args.characters}: expected 1–100000")
    seconds = scene.duration if args.seconds is None else args.seconds
    if not (math.isfinite(seconds) and 0 < seconds <= 3600):
        raise CliError(f"--seconds {args.seconds:g}: expected a duration within (0, 3600] s")
    from .config import SOLVERS

    if args.solver is not None and args.solver not in SOLVERS:
        raise CliError(f"--solver {args.solver!r}: allowed: {', '.join(SOLVERS)}")
    if args.seed is not None and not 0 <= args.seed < 2**63:
        raise CliError(f"--seed {args.seed}: expected an integer within 0–{2**63 - 1}")
    device = _check_device(args.device or "cpu")  # before creating the output directory: a bad device leaves nothing
    if ckpt is not None:
        out = Path(args.resume)
    else:
        out = Path(args.out) if args.out else Path("runs") / scene.name
    _check_out_dir(out)

    with _StopRequest() as stop:
        return _run(args, scene, seconds, out, device, stop, every=every, resume=ckpt)


def _run_settings(args, device, every: float) -> dict:
    """What ``--resume`` needs to start the same run again: the scene (a file by absolute path) and the overrides."""
    name = args.scene or "plaza"
    return {
        "scene": os.path.abspath(name) if os.path.isfile(name) else name,
        "characters": args.characters,
        "seconds": args.seconds,
        "seed": args.seed,
        "solver": args.solver,
        "usd_layout": args.usd_layout,
        "no_preview": bool(args.no_preview),
        "no_usd": bool(args.no_usd),
        "deterministic": bool(args.deterministic),
        "device": str(device),
        "checkpoint_every": every,
    }


def _run(args, scene, seconds, out, device, stop: _StopRequest, *, every: float = 0.0, resume=None) -> int:
    from .checkpoint import CheckpointError, RunCheckpoint, model_fingerprint, remove_stale_temp_files

    want_usd = scene.output.usd and not args.no_usd
    want_preview = scene.output.preview and not args.no_preview
    layout = args.usd_layout or scene.output.usd_layout
    watch = _Stopwatch()
    startup = _process_age()
    if startup is not None:
        watch.stages["startup"] = startup
    t_start = time.perf_counter()
    note = f", a checkpoint every {every:g} s" if every > 0 else ""
    print(f"crowdrise: {scene.name} on {device}, output in {out}/{note}", file=sys.stderr)
    with watch.stage("build"):
        try:
            model = build_scene(
                scene, device=str(device), characters=args.characters, seed=args.seed, solver=args.solver
            )
        except ValueError as e:
            raise CliError(f"cannot build scene {scene.name}: {e}") from None
        model_fp = model_fingerprint(model) if every > 0 or resume is not None else None
        ckpt = resume
        saved = None
        try:
            if resume is not None:
                resume.check_model(model_fp)
                saved = resume.load()
                for d in (out, resume.directory, resume.directory / "frames"):  # the stopped run's writers left them
                    if d.is_dir():
                        remove_stale_temp_files(d)
            elif every > 0:
                if RunCheckpoint.discard(out):
                    print(
                        f"crowdrise: note: discarded the checkpoint of an unfinished earlier run in {out}/ (continue "
                        "such a run with --resume DIR instead)",
                        file=sys.stderr,
                    )
                settings = _run_settings(args, device, every)
                ckpt = RunCheckpoint.start(out, settings, scene, model_fp, poses=want_usd or want_preview)
            elif RunCheckpoint.discard(out):  # an earlier run's: it no longer matches the outputs written here
                print(f"crowdrise: note: discarded the checkpoint of an earlier run in {out}/", file=sys.stderr)
        except CheckpointError as e:
            raise CliError(str(e)) from None

        from .recorder import FrameRecorder, PhaseHistory
        from .simulator import CrowdSimulator

        sim = CrowdSimulator(model)
        fps = model.physics_config.fps
        frames = max(1, round(seconds * fps))
        outputs = []  # (stage, sink) in the order the recorder hands them chunks
        usd = prev = None
        if want_usd:
            from .export_usd import UsdWriter

            usd = UsdWriter(out / "crowd.usd", model, layout=layout)
            outputs.append(("usd chunks", usd))
        if want_preview:
            from .preview import PreviewRenderer, PreviewWriter

            o = scene.output
            rise = "rise on" if getattr(model, "rise_enabled", False) else "rise off"
            renderer = PreviewRenderer(
                model,
                o.preview_size,
                title=scene.name,
                subtitle=f"{model.character_count} characters, {rise}",
                duration=frames / fps,
            )
            prev = PreviewWriter(
                model,
                out,
                renderer=renderer,
                png_every=o.png_every if o.png_every > 0 else None,
                video_fps=o.preview_fps if o.video else None,
                gif_fps=o.preview_fps if o.gif else None,
                gif_scale=o.gif_scale,
                png_times=[frames / fps],  # always a key frame of the final state
            )
            outputs.append(("preview chunks", prev))
        hist = PhaseHistory()
        outputs.append(("history", hist))
        rec = FrameRecorder(model, sim, chunk_frames=64, sinks=[watch.timed_sink(n, s) for n, s in outputs])
        journal = None
        if ckpt is not None:
            journal = ckpt.journal(saved)  # drops recorded chunks from past the checkpoint
            if every > 0:
                rec.add_sink(watch.timed_sink("checkpoint chunks", journal))
        every_frames = max(1, round(every * fps)) if every > 0 else 0
    written: dict[str, Path] = {}
    on_feet = _on_feet_lut()
    try:
        if saved is not None:
            with watch.stage("resume"):
                try:
                    ckpt.replay(saved, journal, [s.write_chunk for _, s in outputs], model)
                    sim.load_state(RunCheckpoint.sim_state(saved))
                    rec.restore(RunCheckpoint.recorder_state(saved))
                except (ValueError, CheckpointError) as e:
                    raise CliError(f"cannot resume {out}: {e}") from None
            print(f"crowdrise: resumed at t = {sim.time:.2f} s from {ckpt.directory}/", file=sys.stderr)
        elif resume is not None:
            print("crowdrise: the run stopped before its first checkpoint; starting it again", file=sys.stderr)
        start = sim.frame
        t_sim = time.perf_counter()
        last = 0.0
        done = start
        if start == 0:
            with watch.stage("record"):
                rec.record()  # frame 0: the initial state
        for f in range(start, frames):
            if stop.signum is not None:
                break
            with watch.stage("first frame" if f == start else "simulate"):
                sim.step_frame()
            with watch.stage("record"):
                rec.record()
            done = f + 1
            if every_frames and done % every_frames == 0 and done < frames:
                with watch.stage("checkpoint"):
                    ckpt.save(sim, rec, journal)
            now = time.perf_counter()
            if now - last >= 0.5 or f == frames - 1:
                last = now
                _progress(sim, done - start, done, frames, t_sim, frames / fps, on_feet)
        sys.stderr.write("\n")
        sim_wall = time.perf_counter() - t_sim
        interrupted = stop.signum is not None and done < frames
        if interrupted and done == start:  # stopped before the first frame: nothing worth writing
            for sink in (usd, prev):
                if sink is not None:
                    sink.abort()
            print("crowdrise: interrupted before the first frame; wrote nothing", file=sys.stderr)
            return stop.exit_code
        if interrupted and every_frames and ckpt.saved_frame != done:
            with watch.stage("checkpoint"):  # before the flush below: the chunk is kept as it is
                ckpt.save(sim, rec, journal)
        with watch.stage("record"):
            rec.flush()
        metrics = sim.metrics()
        if usd is not None:
            with watch.stage("usd"):
                usd.finish(metrics)
            written["usd"] = out / "crowd.usd"
        if prev is not None:
            with watch.stage("preview"):
                written.update(prev.finish(progress=_render_progress))
                prev.renderer.close()
            sys.stderr.write("\n")
            if prev.pngs:
                written["png"] = prev.pngs[0].parent / f"preview_*.png ({len(prev.pngs)})"
        final_phase = sim.phases()
        if scene.output.metrics:
            with watch.stage("metrics"):
                from .plots import plot_phase_timeline, plot_success_by_height, plot_time_to_stand
                from .report import write_metrics

                extra = {
                    "scene": scene.name,
                    "seed": scene.seed if args.seed is None else args.seed,
                    "duration": sim.time,
                }
                if interrupted:
                    extra["interrupted"] = True
                    extra["note"] = f"interrupted at t={sim.time:.3f} s ({signal.Signals(stop.signum).name})"
                written["json"], written["csv"] = write_metrics(out, model, metrics, extra, final_phase=final_phase)
                written["timeline"] = plot_phase_timeline(out / "timeline.png", hist.phases, hist.frames / fps)
                written["time_to_stand"] = plot_time_to_stand(out / "time_to_stand.png", metrics)
                written["success_by_height"] = plot_success_by_height(
                    out / "success_by_height.png", metrics, model.morphologies
                )
    except BaseException:
        sys.stderr.write("\n")
        if usd is not None:
            usd.abort()
        if prev is not None:
            prev.abort()
        raise
    if interrupted:
        msg = f"crowdrise: interrupted at t = {sim.time:.2f} s; wrote {done} frames"
        if every_frames:
            msg += f"; continue the run with: crowdrise run --resume {out}"
        print(msg, file=sys.stderr)
        return stop.exit_code
    profile = _profile(scene, model, device, done, watch, prev, time.perf_counter() - t_start)
    if start:
        profile["resumed_at_frame"] = start
    written["profile"] = _write_json(out / "profile.json", profile)
    if ckpt is not None:
        ckpt.remove()  # the run is complete: its outputs replace the checkpoint
    _print_summary(model, metrics, final_phase, profile, sim_wall, done - start, written)
    return 0


def _render_progress(done: int, total: int):
    if done == total or done % 10 == 0:
        sys.stderr.write(f"\r  rendering the preview: {done} / {total} frames  ")
        sys.stderr.flush()


def _profile(scene, model, device, frames: int, watch: _Stopwatch, prev, wall: float) -> dict:
    """Wall time per stage of the run, for ``profile.json`` and the closing summary."""
    st = dict(watch.stages)
    # the recorder's stage includes the chunks its sinks handle: book those under each sink
    sinks = (
        ("usd chunks", "usd"),
        ("preview chunks", "preview"),
        ("history", "record"),
        ("checkpoint chunks", "checkpoint"),
    )
    for sink, stage in sinks:
        t = st.pop(sink, 0.0)
        st["record"] = st.get("record", 0.0) - t
        st[stage] = st.get(stage, 0.0) + t
    total = wall + st.get("startup", 0.0)
    order = (
        "startup",
        "build",
        "resume",
        "first frame",
        "simulate",
        "record",
        "checkpoint",
        "usd",
        "preview",
        "metrics",
    )
    stages = {k: round(st[k], 3) for k in order if k in st}
    stages["other"] = round(max(0.0, total - sum(stages.values())), 3)
    out = {
        "scene": scene.name,
        "device": str(device),
        "characters": model.character_count,
        "frames": frames,
        "simulated_s": frames / model.physics_config.fps,
        "wall_s": round(total, 3),
        "stages_s": stages,
        "cpu_count": os.cpu_count(),
    }
    if prev is not None:
        out["preview_s"] = {k: round(v, 3) for k, v in prev.timings.items()}
        out["preview_frames_rendered"] = prev.frames_rendered
        out["preview_fps"] = prev.video_fps or prev.gif_fps
    return out


def _write_json(path: Path, data: dict) -> Path:
    from .atomic import write_atomic

    return write_atomic(path, (json.dumps(data, indent=1) + "\n").encode())


def _index_list(indices, limit: int = 40) -> str:
    shown = ", ".join(str(i) for i in indices[:limit])
    return shown + (f", … (+{len(indices) - limit} more in metrics.csv)" if len(indices) > limit else "")


def _print_summary(model, metrics, final_phase, profile: dict, sim_wall: float, frames: int, written):
    from .report import character_records, summarize

    summary = summarize(character_records(model, metrics, final_phase=final_phase))
    n, fell, stood = summary["characters"], summary["fallen"], summary["stood_up"]
    rows = [("characters", f"{n}"), ("fell", f"{fell}")]
    if fell:
        rows.append(
            ("stood back up", f"{stood} of {fell} ({100.0 * stood / fell:.0f} %) on their feet and balanced for 2 s")
        )
        med = summary["median_time_to_stand"]
        if med is not None:
            lo, hi = summary["time_to_stand_range"]
            rows.append(("time to stand", f"median {med:.1f} s from coming to rest ({lo:.1f}–{hi:.1f} s)"))
    if summary["started_rising"]:
        rows.append(
            (
                "started rising",
                f"{summary['started_rising_stood']} of {summary['started_rising']} characters spawned mid-rise "
                "(never knocked over) are on their feet",
            )
        )
    down = summary["still_down"] or 0
    if down:
        by_phase = ", ".join(
            f"{c} {label}" for label, c in sorted(summary["still_down_phases"].items(), key=lambda kv: -kv[1])
        )
        rows.append(("still down", f"{down}: {by_phase}"))
        rows.append(("", "characters " + _index_list(summary["still_down_characters"])))
    else:
        rows.append(("still down", "nobody"))
    rows.append(("standing", f"{summary['standing_at_end']} at the end"))
    names = {"first frame": "first frame (kernel load)", "usd": "USD"}
    stages = ", ".join(f"{names.get(k, k)} {v:.1f}" for k, v in profile["stages_s"].items() if v >= 0.05)
    rows.append(("wall time", f"{profile['wall_s']:.1f} s ({frames / sim_wall:.1f} frames/s simulating and recording)"))
    rows.append(("stages [s]", stages))
    if "preview_s" in profile:
        p = profile["preview_s"]
        rows.append(
            (
                "preview [s]",
                f"{profile['preview_frames_rendered']} frames: render {p['render']:.1f}, panel {p['panel']:.1f}, "
                f"MP4 {p['mp4']:.1f}, GIF {p['gif']:.1f}, PNG {p['png']:.1f}",
            )
        )
    for i, path in enumerate(written.values()):
        rows.append(("output files" if i == 0 else "", str(path)))
    width = max(len(k) for k, _ in rows)
    print()
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    if not getattr(model, "rise_enabled", False):
        print(
            "\n  note: the rise controller is off in this scene (rise = false under [characters]), so nobody who "
            "falls gets back up."
        )
    return summary


if __name__ == "__main__":
    sys.exit(main())
