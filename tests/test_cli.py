"""The crowdrise command line: validate, scenes, a short run end to end, pre-flight errors."""

import json

import numpy as np
import pytest
from conftest import make_fake_model

from crowdrise.cli import main
from crowdrise.model import RisePhase, phase_label


def test_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "examples:" in out and "crowdrise run" in out


def test_scenes(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    assert "plaza" in out and "stadium" in out and "variety" in out


def test_validate(tmp_path, capsys):
    assert main(["validate", "plaza"]) == 0
    assert "valid" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text("[physics]\nsubsteps = 3\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("crowdrise: error:") and "physics.substeps" in err and "Traceback" not in err
    assert main(["validate", str(tmp_path / "missing.toml")]) == 2


def test_run_writes_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "plaza", "--characters", "3", "--seconds", "0.3", "--out", str(out)]) == 0
    for name in ("crowd.usd", "metrics.json", "metrics.csv", "preview.mp4", "timeline.png"):
        assert (out / name).stat().st_size > 0, name
    pngs = list(out.glob("preview_*.png"))
    assert pngs and all(p.stat().st_size > 0 for p in pngs)
    text = capsys.readouterr().out
    for row in ("characters", "fell", "still down", "standing", "wall time", "stages [s]"):
        assert f"  {row}" in text, row
    profile = json.loads((out / "profile.json").read_text())
    assert profile["frames"] == 18 and profile["characters"] == 3
    stages = profile["stages_s"]
    assert {"build", "simulate", "usd", "preview", "metrics"} <= set(stages)
    assert sum(stages.values()) == pytest.approx(profile["wall_s"], abs=0.01)
    assert profile["preview_frames_rendered"] >= 3


def test_closing_summary_counts_the_recovery(capsys):
    """The closing summary says how many fell, how many stood back up, their median time to stand from rest, and
    who is still down (indices and phases)."""
    from crowdrise.cli import _print_summary

    model = make_fake_model(5)
    model.initial_phase = np.full(5, int(RisePhase.STANDING))
    model.rise_enabled = True
    metrics = {
        "time_fallen": np.array([1.0, 1.0, 1.0, 1.0, -1.0]),
        "time_rested": np.array([3.0, 3.0, 4.0, 4.0, -1.0]),
        "time_stood": np.array([7.0, 9.0, -1.0, -1.0, -1.0]),
    }
    final = np.array([RisePhase.STANDING, RisePhase.STANDING, RisePhase.SETTLING, RisePhase.RESTING, 1])
    profile = {"wall_s": 12.0, "stages_s": {"build": 1.0, "simulate": 11.0}}
    summary = _print_summary(model, metrics, final, profile, 10.0, 60, {})
    text = capsys.readouterr().out
    assert summary["stood_up"] == 2
    assert "fell           4" in text
    assert "stood back up  2 of 4 (50 %)" in text
    assert "median 5.0 s from coming to rest (4.0–6.0 s)" in text
    assert f"still down     2: 1 {phase_label(RisePhase.SETTLING)}, 1 {phase_label(RisePhase.RESTING)}" in text
    assert "characters 2, 3" in text
    assert "standing       3 at the end" in text
    assert "note:" not in text  # the rise is on


def test_run_unwritable_out(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["run", "plaza", "--out", str(f / "sub")]) == 2
    err = capsys.readouterr().err
    assert "crowdrise: error:" in err and "output directory" in err
    assert "t =" not in err  # failed before simulating


def test_run_bad_device_and_solver(tmp_path, capsys):
    assert main(["run", "plaza", "--device", "cuda:7", "--out", str(tmp_path)]) == 2
    assert "available devices" in capsys.readouterr().err
    assert main(["run", "plaza", "--solver", "bullet", "--out", str(tmp_path)]) == 2
    assert "--solver" in capsys.readouterr().err
