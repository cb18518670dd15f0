"""Per-character metrics tables (JSON + CSV) with a crowd summary, written atomically.

Times in :data:`~crowdrise.model.METRIC_NAMES` are simulation times [s] with -1 meaning "not reached"; they
become ``null`` in JSON and empty cells in CSV, as do derived values that depend on them.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import uuid
from pathlib import Path

import numpy as np

from .model import RisePhase

__all__ = ["character_records", "summarize", "write_metrics"]

MORPHOLOGY_FIELDS = ("height", "mass", "leg_scale", "arm_scale", "torso_scale", "girth_scale", "strength")
RECORD_FIELDS = (
    "index",
    *MORPHOLOGY_FIELDS,
    "final_phase",
    "time_fallen",
    "time_rested",
    "time_stood",
    "time_to_rest",
    "time_to_stand",
    "rise_time",
    "attempts",
    "success",
    "balanced_fraction",
    "slip",
    "peak_torque_ratio",
    "limit_violation_time",
)
"""Columns of ``metrics.csv`` / keys of each record in ``metrics.json``."""
_TIME_METRICS = ("time_fallen", "time_rested", "time_stood", "rise_time")


def _value(metrics: dict, name: str, c: int) -> float | None:
    if name not in metrics:
        return None
    v = float(np.asarray(metrics[name]).reshape(-1)[c])
    if not math.isfinite(v) or (name in _TIME_METRICS and v < 0.0):
        return None
    return v


def _diff(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def character_records(
    model, metrics: dict, *, duration: float | None = None, final_phase: np.ndarray | None = None
) -> list[dict]:
    """One dict per character: morphology, raw and derived metrics (``None`` where not reached).

    Args:
        model: The :class:`~crowdrise.model.CrowdModel` (``morphologies`` are read).
        metrics: Name -> per-character array, e.g. :meth:`crowdrise.CrowdSimulator.metrics`.
        duration: Simulated time [s], for ``balanced_fraction = balanced_time / duration``.
        final_phase: Phase per character at the end (optional), reported by name.

    ``success`` is ``True`` if a fallen character stood back up, ``False`` if it fell and did not, ``None`` if it
    never fell (dropped characters, starting in ``FALLING``, fell at t = 0).
    ``time_to_rest = time_rested - time_fallen``, ``time_to_stand = time_stood - time_fallen``.
    """
    records = []
    initial = getattr(model, "initial_phase", None)
    for c in range(model.character_count):
        morph = model.morphologies[c]
        fallen = _value(metrics, "time_fallen", c)
        if fallen is None and initial is not None and int(initial[c]) == RisePhase.FALLING:
            fallen = 0.0  # dropped characters start falling at t = 0 without a fall event
        rested = _value(metrics, "time_rested", c)
        stood = _value(metrics, "time_stood", c)
        if stood is not None and fallen is not None and stood < fallen:
            stood = None  # stood before the (last) fall: not a recovery
        balanced = _value(metrics, "balanced_time", c)
        attempts = _value(metrics, "attempts", c)
        rec = {"index": c, **{f: float(getattr(morph, f)) for f in MORPHOLOGY_FIELDS}}
        rec["final_phase"] = None if final_phase is None else RisePhase(int(final_phase[c])).name
        rec.update(
            time_fallen=fallen,
            time_rested=rested,
            time_stood=stood,
            time_to_rest=_diff(rested, fallen),
            time_to_stand=_diff(stood, fallen),
            rise_time=_value(metrics, "rise_time", c),
            attempts=None if attempts is None else int(attempts),
            success=None if fallen is None else stood is not None,
            balanced_fraction=None if balanced is None or not duration else min(1.0, balanced / duration),
            slip=_value(metrics, "support_slip", c),
            peak_torque_ratio=_value(metrics, "peak_torque_ratio", c),
            limit_violation_time=_value(metrics, "limit_violation_time", c),
        )
        records.append(rec)
    return records


def _median(values) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


def summarize(records: list[dict]) -> dict:
    """Crowd summary of :func:`character_records`: counts, success rate, medians."""
    fallen = [r for r in records if r["time_fallen"] is not None]
    stood = [r for r in fallen if r["success"]]
    phases: dict[str, int] = {}
    for r in records:
        if r["final_phase"] is not None:
            phases[r["final_phase"]] = phases.get(r["final_phase"], 0) + 1
    return {
        "characters": len(records),
        "fallen": len(fallen),
        "rested": sum(r["time_rested"] is not None for r in records),
        "stood_up": len(stood),
        "success_rate": len(stood) / len(fallen) if fallen else None,
        "median_time_to_rest": _median(r["time_to_rest"] for r in records),
        "median_time_to_stand": _median(r["time_to_stand"] for r in records),
        "median_attempts": _median(r["attempts"] for r in fallen),
        "median_balanced_fraction": _median(r["balanced_fraction"] for r in records),
        "max_peak_torque_ratio": max(
            (r["peak_torque_ratio"] for r in records if r["peak_torque_ratio"] is not None), default=None
        ),
        "final_phase_counts": phases,
    }


def _atomic_write_text(path: Path, text: str):
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_metrics(
    out_dir: str | os.PathLike,
    model,
    metrics: dict,
    summary_extra: dict | None = None,
    *,
    final_phase: np.ndarray | None = None,
) -> tuple[Path, Path]:
    """Writes ``metrics.json`` (``{"summary": ..., "characters": [...]}``) and ``metrics.csv`` atomically.

    Args:
        out_dir: Output directory (created if missing).
        model: The :class:`~crowdrise.model.CrowdModel`.
        metrics: Name -> per-character array, e.g. :meth:`crowdrise.CrowdSimulator.metrics`.
        summary_extra: Extra summary entries (scene name, seed, ...); a ``"duration"`` [s] entry also
            enables ``balanced_fraction``.
        final_phase: Phase per character at the end of the run (optional).

    Returns:
        The JSON and CSV paths.
    """
    summary_extra = dict(summary_extra or {})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = character_records(model, metrics, duration=summary_extra.get("duration"), final_phase=final_phase)
    summary = {**summarize(records), **summary_extra}
    json_path, csv_path = out / "metrics.json", out / "metrics.csv"
    _atomic_write_text(json_path, json.dumps({"summary": summary, "characters": records}, indent=1) + "\n")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=RECORD_FIELDS, lineterminator="\n")
    writer.writeheader()
    for r in records:
        writer.writerow({k: "" if r[k] is None else r[k] for k in RECORD_FIELDS})
    _atomic_write_text(csv_path, buf.getvalue())
    return json_path, csv_path
