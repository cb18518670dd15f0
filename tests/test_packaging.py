"""The built wheel installs kernels as ``crowdrise.kernels`` and ships the scene files (a real wheel build)."""

from __future__ import annotations

import pathlib
import subprocess
import sys
import zipfile

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_wheel_layout(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT), "-w", str(tmp_path)],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("crowdrise-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"crowdrise", next(t for t in tops if t.endswith(".dist-info"))}, tops
    assert "crowdrise/kernels/controller.py" in names
    assert any(n.startswith("crowdrise/scenes/") and n.endswith(".toml") for n in names)
