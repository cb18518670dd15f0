"""Resumable runs: a checkpoint holds everything that determines the rest of a run, so a run killed with SIGKILL
and resumed writes the same outputs, bit for bit on the CPU, as one that never stopped."""

import dataclasses
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from crowdrise.checkpoint import RunCheckpoint, model_fingerprint
from crowdrise.cli import main
from crowdrise.scene import build_scene, load_scene
from crowdrise.simulator import CrowdSimulator

# A few characters, a blast that knocks them over, 2.5 s: 150 frames, small enough for a 2-core CPU.
SCENE = """\
name = "tiny"
seed = 3
duration = 2.5

[characters]
count = 3
layout = "grid"
spacing = 1.0

[physics]
fps = 60.0
substeps = 10

[[events]]
kind = "blast"
time = 0.3
duration = 0.1
center = [0.0, 0.0, 0.5]
magnitude = 120.0
radius = 4.0

[output]
usd_layout = "rigid"
preview = false
"""

OUTPUTS = ("metrics.json", "metrics.csv", "crowd.usd", "timeline.png")


@pytest.fixture
def scene_file(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(SCENE)
    return path


def _states_equal(a: dict, b: dict) -> list[str]:
    return [k for k in a if not np.array_equal(a[k], b[k], equal_nan=True)]


@pytest.mark.filterwarnings("ignore:Geom .* authored margin")
@pytest.mark.parametrize("solver", ["xpbd", "xpbd-deterministic", "mujoco"])
def test_save_load_step_is_bit_identical(scene_file, tmp_path, solver):
    """save_state → .npz → load_state into a simulator of a freshly built model → step equals never stopping."""
    if solver == "mujoco":
        pytest.importorskip("mujoco")
    scene = load_scene(scene_file)
    if solver == "xpbd-deterministic":  # ordered accumulation and sorted contacts: other solver / pipeline buffers
        solver = "xpbd"
        scene = dataclasses.replace(scene, physics=dataclasses.replace(scene.physics, deterministic=True))
    model_a = build_scene(scene, device="cpu", solver=solver)
    fp = model_fingerprint(model_a)
    a = CrowdSimulator(model_a)
    for _ in range(24):  # mid-blast (0.3-0.4 s): events, falls and contacts in flight
        a.step_frame()
    path = tmp_path / "state.npz"
    np.savez(path, **a.save_state())
    for _ in range(30):
        a.step_frame()
    expected = a.save_state()

    model_b = build_scene(scene, device="cpu", solver=solver)
    assert model_fingerprint(model_b) == fp  # the rebuilt crowd is the same crowd
    b = CrowdSimulator(model_b)
    with np.load(path) as z:
        b.load_state({k: z[k] for k in z.files})
    assert b.frame == 24
    for _ in range(30):
        b.step_frame()
    got = b.save_state()
    assert set(got) == set(expected)
    assert _states_equal(expected, got) == []
    assert np.array_equal(a.body_transforms(), b.body_transforms())
    assert a.state_0.phase.numpy().tolist() != [1, 1, 1]  # the blast did knock them over


def test_state_1_is_rewritten_before_it_is_read(scene_file):
    """At a frame boundary the first substep reads only state_0 and overwrites state_1: garbage in state_1 changes
    nothing. (Checkpoints save both buffers anyway, at ~1.4 kB a character, so they stay exact if a kernel ever
    reads the other buffer; this test then says that the step's data flow changed.)"""
    scene = load_scene(scene_file)
    sims = [CrowdSimulator(build_scene(scene, device="cpu")) for _ in range(2)]
    for sim in sims:
        for _ in range(20):
            sim.step_frame()
    saved = sims[1].save_state()
    sims[1].load_state({k: np.full_like(v, 7) if k.startswith("state_1/") else v for k, v in saved.items()})
    for sim in sims:
        for _ in range(10):
            sim.step_frame()
    assert _states_equal(sims[0].save_state(), sims[1].save_state()) == []


def _run_cli(log: Path, *args) -> subprocess.Popen:
    """``crowdrise run ARGS`` as a real process (its output in ``log``: a pipe nobody reads could fill up)."""
    with open(log, "wb") as f:
        return subprocess.Popen([sys.executable, "-m", "crowdrise.cli", "run", *map(str, args)], stdout=f, stderr=f)


def _wait_for_checkpoint(proc: subprocess.Popen, state: Path, min_frame: int, timeout: float = 240.0) -> int:
    """Polls the checkpoint until it is at ``min_frame`` or later; returns its frame."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if proc.poll() is not None:
            raise AssertionError(f"the run ended (rc {proc.returncode}) before a checkpoint at frame {min_frame}")
        if state.is_file():
            try:
                with np.load(state) as z:
                    frame = int(z["sim/frame"])
            except (OSError, ValueError, KeyError):  # replaced while being opened: read the next one
                frame = -1
            if frame >= min_frame:
                return frame
        time.sleep(0.02)
    raise AssertionError("no checkpoint in time")


def _usd_samples(path: Path) -> dict:
    from pxr import Usd

    stage = Usd.Stage.Open(str(path))
    out = {}
    for prim in stage.Traverse():
        for attr in prim.GetAttributes():
            for t in attr.GetTimeSamples():
                out[(str(attr.GetPath()), t)] = np.array(attr.Get(t))
    return out


def test_resume_after_sigkill_is_bit_identical(scene_file, tmp_path, capsys):
    ref = tmp_path / "uninterrupted"
    assert main(["run", str(scene_file), "--out", str(ref), "--checkpoint-every", "0"]) == 0
    assert not (ref / "checkpoint").exists()

    run = tmp_path / "killed"
    proc = _run_cli(tmp_path / "killed.log", scene_file, "--out", run, "--checkpoint-every", "0.5")
    try:
        # 1.5 s in: a chunk of recorded frames is stored and the recorder's next chunk is partly filled
        frame = _wait_for_checkpoint(proc, run / "checkpoint" / "state.npz", min_frame=90)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert 90 <= frame < 150
    assert not (run / "metrics.json").exists()
    assert list((run / "checkpoint" / "frames").glob("*.npz"))
    spare = tmp_path / "killed_copy"  # for the refusals below
    shutil.copytree(run, spare)

    capsys.readouterr()
    assert main(["run", "--resume", str(run)]) == 0
    err = capsys.readouterr().err
    assert "resumed at t = " in err
    for name in OUTPUTS:
        assert (run / name).read_bytes() == (ref / name).read_bytes(), name
    # the final body transforms (the rigid layout's translate / orient samples), every sample, bit for bit
    a, b = _usd_samples(ref / "crowd.usd"), _usd_samples(run / "crowd.usd")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert any(t == 150.0 for _, t in a)
    assert not (run / "checkpoint").exists()  # removed when the run completed
    assert not [p.name for p in run.iterdir() if p.name.startswith(".")]  # the killed writers' temp files are gone
    assert json.loads((run / "profile.json").read_text())["resumed_at_frame"] == frame

    # a finished run has nothing to resume
    assert main(["run", "--resume", str(run)]) == 2
    assert "has finished" in capsys.readouterr().err
    # --resume takes the run's own settings
    assert main(["run", "--resume", str(spare), "--characters", "4"]) == 2
    assert "drop --characters" in capsys.readouterr().err
    # other code than the run's
    manifest_path = spare / "checkpoint" / "run.json"
    manifest = json.loads(manifest_path.read_text())
    changed = dict(manifest, code={**manifest["code"], "files": {**manifest["code"]["files"]}})
    changed["code"]["files"]["crowdrise/simulator.py"] = "0" * 64
    manifest_path.write_text(json.dumps(changed))
    assert main(["run", "--resume", str(spare)]) == 2
    err = capsys.readouterr().err
    assert "the code differs" in err and "crowdrise/simulator.py" in err
    manifest_path.write_text(json.dumps(manifest))
    # an edited scene
    scene_file.write_text(SCENE.replace("magnitude = 120.0", "magnitude = 90.0"))
    assert main(["run", "--resume", str(spare)]) == 2
    assert "has changed since the run started" in capsys.readouterr().err
    assert (spare / "checkpoint" / "state.npz").is_file()  # refusals leave the checkpoint alone
    scene_file.write_text(SCENE.replace("seed = 3", "seed = 3  # edited comment"))  # values count, not the text
    # killed before its first checkpoint: the run starts again from its start, with its settings
    (spare / "checkpoint" / "state.npz").unlink()
    assert main(["run", "--resume", str(spare)]) == 0
    assert "before its first checkpoint" in capsys.readouterr().err
    for name in OUTPUTS:
        assert (spare / name).read_bytes() == (ref / name).read_bytes(), name


def test_interrupt_checkpoints_and_resumes(scene_file, tmp_path, capsys):
    """Ctrl-C (SIGINT) stops the run with partial outputs and a checkpoint at the frame it stopped at; the resume
    keeps the run's flags (--deterministic here)."""
    ref = tmp_path / "uninterrupted"
    assert main(["run", str(scene_file), "--out", str(ref), "--checkpoint-every", "0", "--deterministic"]) == 0
    run = tmp_path / "stopped"
    log = tmp_path / "stopped.log"
    proc = _run_cli(log, scene_file, "--out", run, "--checkpoint-every", "1.0", "--deterministic")
    try:
        _wait_for_checkpoint(proc, run / "checkpoint" / "state.npz", min_frame=60)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = log.read_text()
    assert proc.returncode == 128 + signal.SIGINT, err
    assert f"crowdrise run --resume {run}" in err
    summary = json.loads((run / "metrics.json").read_text())["summary"]
    assert summary["interrupted"] is True
    saved = RunCheckpoint.open(run).load()
    assert int(saved["sim/frame"]) == round(summary["duration"] * 60)  # a checkpoint where it stopped

    assert main(["run", "--resume", str(run)]) == 0
    for name in OUTPUTS:
        assert (run / name).read_bytes() == (ref / name).read_bytes(), name
