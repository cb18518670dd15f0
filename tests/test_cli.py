"""The crowdrise command line: validate, scenes, a short run end to end, pre-flight errors."""

import pytest

from crowdrise.cli import main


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
    assert "characters" in text and "wall time" in text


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
