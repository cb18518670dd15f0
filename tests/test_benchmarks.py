"""The benchmark programs run end to end at tiny sizes and keep their interfaces: the flags other tools call
and the JSON keys they read (``rise_success.py``'s are named by the rise issue). Subprocesses, CPU device."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def _run(args: list[str], out: Path, timeout: float = 600.0) -> tuple[dict, str]:
    proc = subprocess.run(
        [sys.executable, *args, "--out", str(out)],
        check=False,
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return json.loads(out.read_text()), proc.stdout


def test_rise_success_interface(tmp_path):
    data, stdout = _run(
        [
            "benchmarks/rise_success.py",
            "--trials",
            "2",
            "--seed",
            "1",
            "--device",
            "cpu",
            "--start",
            "crouch",
            "--seconds",
            "1.0",
            "--girth",
            "0.9,1.1",
            "--arm-scale",
            "0.95,1.05",
            "--leg-scale",
            "1.02",
        ],
        tmp_path / "rise.json",
    )
    for key in (
        "success_rate",
        "time_to_stand_median_s",
        "time_to_stand_p95_s",
        "balanced_fraction",
        "trials",
        "device",
        "records",
        "reached",
    ):
        assert key in data, key
    assert data["trials"] == 2 and len(data["records"]) == 2
    assert all("furthest_step" in r and "success" in r for r in data["records"])
    assert all(0.9 <= r["girth"] <= 1.1 for r in data["records"]) and data["girth"] == [0.9, 1.1]
    assert data["success_by_girth"] and all(k.count("-") == 1 for k in data["success_by_girth"])
    assert all(0.95 <= r["arm_scale"] <= 1.05 and r["leg_scale"] == 1.02 for r in data["records"])
    assert data["arm_scale"] == [0.95, 1.05] and data["success_by_arm_scale"] and data["success_by_leg_scale"] == {}
    assert "rise.success_rate " in stdout


def test_soak_interface(tmp_path):
    data, stdout = _run(
        [
            "benchmarks/soak.py",
            "--device",
            "cpu",
            "--characters",
            "4",
            "--minutes",
            "0.1",
            "--blast-every",
            "3",
            "--inject-fault",
            "1.0",
        ],
        tmp_path / "soak.json",
    )
    verdict = data["verdict"]
    assert verdict["zero_non_finite"] and verdict["workload_ok"]
    assert len(data["rows"]) == 1 and data["rows"][0]["falls"] >= 1
    assert "soak.zero_non_finite True" in stdout
    # the injected fault: character 0 is quarantined, and what preceded it is recorded
    assert verdict["quarantined_at_end"] == 1
    (record,) = verdict["quarantine_preceded_by"]
    assert record["character"] == 0 and record["fastest_body"] is not None
    assert record["worst_limit_dof"] is not None and record["max_dof_speed_rad_s"] >= 0.0
    buffers = verdict["contact_buffers"]
    assert 0 < buffers["rigid_contacts_peak"] <= buffers["rigid_contact_max"]
    assert 0 < buffers["candidate_pairs_peak"] <= buffers["candidate_pairs_max"]


@pytest.mark.parametrize("layout", ["shared"])
def test_throughput_interface(tmp_path, layout):
    data, _ = _run(
        [
            "benchmarks/throughput.py",
            "--device",
            "cpu",
            "--counts",
            "16",
            "--layouts",
            layout,
            "--build-count",
            "0",
            "--mujoco-threads",
            "1",
            "--plot",
            str(tmp_path / "t.png"),
        ],
        tmp_path / "throughput.json",
    )
    assert {"device", "date", "rows"} <= set(data)
    engines = {r["engine"] for r in data["rows"]}
    assert engines == {"crowdrise", "mujoco"}
    for r in data["rows"]:
        for key in (
            "layout",
            "character_count",
            "controller",
            "dt",
            "char_steps_per_s",
            "realtime_factor",
            "ms_per_step",
        ):
            assert key in r, key
    assert (tmp_path / "t.png").stat().st_size > 0


def test_stability_probe_interface(tmp_path):
    data, stdout = _run(
        ["benchmarks/stability.py", "--device", "cpu", "--types", "1", "--seconds", "2.5"], tmp_path / "stab.json"
    )
    for key in ("unstable", "unstable_lying", "unstable_types", "workload_ok", "characters", "device", "records"):
        assert key in data, key
    assert data["characters"] == 4 and len(data["records"]) == 4
    assert data["workload_ok"] and "stability.unstable " in stdout
