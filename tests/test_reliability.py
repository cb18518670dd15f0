"""Reliability of real runs in subprocesses: SIGTERM / SIGINT leave valid outputs (or none), determinism across
processes, and bad input failing before any simulation with one clear message and exit code 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from crowdrise.cli import main

PY = sys.executable
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def _start_run(out: Path, log: Path) -> subprocess.Popen:
    cmd = [PY, "-m", "crowdrise.cli", "run", "plaza", "--characters", "4", "--seconds", "30", "--out", str(out)]
    with open(log, "wb") as f:
        return subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=ENV, cwd=out.parent)


def _wait_simulating(proc: subprocess.Popen, log: Path, timeout: float = 240.0):
    """Until the progress line shows a simulated frame (the first start may compile kernels)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert proc.poll() is None, f"run ended early:\n{log.read_text(errors='replace')}"
        if "t = " in log.read_text(errors="replace"):
            return
        time.sleep(0.2)
    proc.kill()
    pytest.fail(f"no progress line after {timeout} s:\n{log.read_text(errors='replace')}")


def _check_outputs(out: Path):
    leftovers = [p.name for p in out.iterdir() if ".tmp" in p.name or p.name.startswith(".")]
    assert not leftovers, f"temporary files left behind: {leftovers}"
    usd = out / "crowd.usd"
    if not usd.exists():
        return False
    from pxr import Usd

    from crowdrise.export_usd import validate_stage

    assert validate_stage(usd) == []
    stage = Usd.Stage.Open(str(usd))
    assert stage.GetEndTimeCode() > stage.GetStartTimeCode()
    summary = json.loads((out / "metrics.json").read_text())["summary"]
    assert summary["interrupted"] is True and "interrupted at t=" in summary["note"]
    assert 0 < summary["duration"] < 30
    return True


def test_sigterm_and_sigint_leave_valid_outputs(tmp_path):
    runs = {}
    for sig in (signal.SIGTERM, signal.SIGINT):  # both at once: 2 cores, and the second start finds warm caches
        out = tmp_path / sig.name
        out.mkdir()
        log = tmp_path / f"{sig.name}.log"
        runs[sig] = (out, log, _start_run(out, log))
    for sig, (_, log, proc) in runs.items():
        _wait_simulating(proc, log)
        time.sleep(1.0)
        proc.send_signal(sig)
    for sig, (out, log, proc) in runs.items():
        try:
            rc = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f"{sig.name}: run did not exit within 30 s")
        text = log.read_text(errors="replace")
        assert rc == 128 + sig, f"{sig.name}: exit code {rc}\n{text}"
        assert "Traceback" not in text, text
        last = text.strip().splitlines()[-1]
        assert last.startswith("crowdrise: interrupted"), text
        assert _check_outputs(out), f"{sig.name}: no USD written\n{text}"
        assert "wrote" in last and "frames" in last


_DETERMINISM = """
import sys
import numpy as np
from crowdrise import CrowdSimulator
from crowdrise.scene import build_scene, load_scene
out = sys.argv[1]
for seed in map(int, sys.argv[2:]):
    sim = CrowdSimulator(build_scene(load_scene("variety"), device="cpu", characters=3, seed=seed))
    for _ in range(20):
        sim.step_frame()
    np.save(f"{out}/body_q_{seed}.npy", sim.state.physics.body_q.numpy())
"""


def test_determinism_across_processes(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    procs = [
        subprocess.Popen([PY, "-c", _DETERMINISM, str(a), "0", "1"], env=ENV, stderr=subprocess.PIPE),
        subprocess.Popen([PY, "-c", _DETERMINISM, str(b), "0"], env=ENV, stderr=subprocess.PIPE),
    ]
    for p in procs:
        _, err = p.communicate(timeout=240)
        assert p.returncode == 0, err.decode(errors="replace")
    q_a, q_b, q_other = (np.load(p) for p in (a / "body_q_0.npy", b / "body_q_0.npy", a / "body_q_1.npy"))
    assert q_a.shape == q_b.shape and np.all(np.isfinite(q_a))
    assert q_a.tobytes() == q_b.tobytes(), "same scene and seed differ between processes"
    assert q_a.tobytes() != q_other.tobytes(), "a different seed gave the same result"


# ------------------------------------------------------------------------------------------------ bad input
def _bad_cases(tmp_path: Path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    typo = tmp_path / "typo.toml"
    typo.write_text('[characters]\ncount = 4\nlayuot = "grid"\n')
    return {
        "unwritable": ([str(blocker / "sub" / "out")], "output directory"),
        "device": (["--device", "cuda:7"], "cuda:7"),
        "characters": (["--characters", "0"], "--characters 0"),
        "seconds": (["--seconds", "-1"], "--seconds -1"),
        "seed": (["--seed", "-5"], "--seed -5"),
        "typo": ([str(typo)], "characters.layuot"),
    }


@pytest.mark.parametrize("case", ["unwritable", "device", "characters", "seconds", "seed", "typo"])
def test_bad_input_fails_before_simulating(case, tmp_path, capsys):
    args, expected = _bad_cases(tmp_path)[case]
    out = tmp_path / "out"
    if case == "unwritable":
        argv = ["run", "plaza", "--out", args[0]]
    elif case == "typo":
        argv = ["run", args[0], "--out", str(out)]
    else:
        argv = ["run", "plaza", "--out", str(out), *args]
    t0 = time.perf_counter()
    rc = main(argv)
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("crowdrise: error:"), err
    assert expected in lines[0], err
    assert "frames/s" not in err and "Traceback" not in err  # no progress line: nothing simulated
    assert not out.exists(), "output directory created before the input was checked"
    assert elapsed < 20


def test_bad_input_exit_code_in_subprocess(tmp_path):
    t0 = time.perf_counter()
    r = subprocess.run(
        [PY, "-m", "crowdrise.cli", "run", "plaza", "--device", "cuda:7", "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
        check=False,
    )
    assert r.returncode == 2, r.stderr
    assert "crowdrise: error:" in r.stderr and "cuda:7" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()
    assert time.perf_counter() - t0 < 20
