"""Per-character metrics tables (JSON + CSV) with a crowd summary, written atomically.

Times in :data:`~crowdrise.model.METRIC_NAMES` are simulation times [s] with -1 meaning "not reached"; they
become ``null`` in JSON and empty cells in CSV, as do derived values that depend on them.

A character *stood back up* if it fell (``time_fallen``) and later held the stood-up criteria for the 2 s hold
(``time_stood``, the start of that hold). Its *time to stand* is measured from coming to rest, as the paper's rise
starts there: ``time_stood - time_rested``, or ``- time_fallen`` for one that got up without ever resting.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from .atomic import write_atomic
from .model import RisePhase, phase_group, phase_label

__all__ = ["character_records", "summarize", "time_to_stand", "write_metrics"]

MORPHOLOGY_FIELDS = ("height", "mass", "leg_scale", "arm_scale", "torso_scale", "girth_scale", "strength")
RECORD_FIELDS = (
    "index",
    *MORPHOLOGY_FIELDS,
    "start_phase",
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


def _stand_from(fallen: float | None, rested: float | None, stood: float | None) -> float | None:
    """When the time to stand starts: the rest that led to the stand, else the fall."""
    if rested is not None and stood is not None and (fallen is None or fallen <= rested <= stood):
        return rested
    return fallen


def time_to_stand(metrics: dict) -> np.ndarray:
    """Time to stand per character [s] (NaN where it did not stand back up), as in :func:`character_records`.

    Args:
        metrics: Per-character ``time_fallen``, ``time_rested`` (optional) and ``time_stood`` (-1 = not reached).
    """
    fallen = np.asarray(metrics["time_fallen"], dtype=np.float64).reshape(-1)
    stood = np.asarray(metrics["time_stood"], dtype=np.float64).reshape(-1)
    rested = np.asarray(metrics.get("time_rested", np.full_like(fallen, -1.0)), dtype=np.float64).reshape(-1)
    ok = np.isfinite(fallen) & np.isfinite(stood) & (fallen >= 0.0) & (stood >= fallen)
    from_rest = np.isfinite(rested) & (rested >= fallen) & (rested <= stood)
    start = np.where(from_rest, rested, fallen)
    return np.where(ok, stood - start, np.nan)


def _on_feet(phase: int) -> bool:
    return phase_group(phase) == int(RisePhase.STANDING)


def _name(phase) -> str | None:
    if phase is None:
        return None
    p = int(phase)
    return RisePhase(p).name if p in RisePhase._value2member_map_ else str(p)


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
    ``time_to_rest = time_rested - time_fallen``; ``time_to_stand = time_stood - time_rested`` (``- time_fallen``
    if it stood up without coming to rest first). ``start_phase`` / ``final_phase`` are
    :class:`~crowdrise.model.RisePhase` names.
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
        rec["start_phase"] = None if initial is None else _name(initial[c])
        rec["final_phase"] = None if final_phase is None else _name(final_phase[c])
        rec.update(
            time_fallen=fallen,
            time_rested=rested,
            time_stood=stood,
            time_to_rest=_diff(rested, fallen),
            time_to_stand=_diff(stood, _stand_from(fallen, rested, stood)),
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


def _phase_of(name: str | None) -> int | None:
    if name is None:
        return None
    member = RisePhase.__members__.get(name)
    return int(member) if member is not None else int(name)


def summarize(records: list[dict]) -> dict:
    """Crowd summary of :func:`character_records`: counts, success rate, medians, who is still down.

    ``fallen``: characters that fell; ``stood_up``: of those, how many stood back up (the 2 s hold done);
    ``median_time_to_stand`` / ``time_to_stand_range``: over those, from coming to rest [s]; ``standing_at_end`` /
    ``still_down``: characters on / off their feet at the end (``still_down_characters``: their indices,
    ``still_down_phases``: how many per :func:`~crowdrise.model.phase_label`); ``started_rising`` /
    ``started_rising_stood``: characters spawned mid-rise (e.g. crouched) that never fell, and how many of them
    are on their feet at the end. Counts that need the final phase are ``None`` without it.
    """
    fallen = [r for r in records if r["time_fallen"] is not None]
    stood = [r for r in fallen if r["success"]]
    phases: dict[str, int] = {}
    for r in records:
        if r["final_phase"] is not None:
            phases[r["final_phase"]] = phases.get(r["final_phase"], 0) + 1
    have_final = bool(records) and all(r["final_phase"] is not None for r in records)
    down = [r for r in records if have_final and not _on_feet(_phase_of(r["final_phase"]))]
    down_phases: dict[str, int] = {}
    for r in down:
        label = phase_label(_phase_of(r["final_phase"]))
        down_phases[label] = down_phases.get(label, 0) + 1
    rising = [
        r
        for r in records
        if r.get("start_phase") is not None
        and r["time_fallen"] is None
        and phase_group(_phase_of(r["start_phase"])) in _RISE_GROUPS
    ]
    tts = [r["time_to_stand"] for r in stood if r["time_to_stand"] is not None]
    return {
        "characters": len(records),
        "fallen": len(fallen),
        "rested": sum(r["time_rested"] is not None for r in records),
        "stood_up": len(stood),
        "success_rate": len(stood) / len(fallen) if fallen else None,
        "median_time_to_rest": _median(r["time_to_rest"] for r in records),
        "median_time_to_stand": _median(tts),
        "time_to_stand_range": [min(tts), max(tts)] if tts else None,
        "median_attempts": _median(r["attempts"] for r in fallen),
        "median_balanced_fraction": _median(r["balanced_fraction"] for r in records),
        "max_peak_torque_ratio": max(
            (r["peak_torque_ratio"] for r in records if r["peak_torque_ratio"] is not None), default=None
        ),
        "final_phase_counts": phases,
        "standing_at_end": len(records) - len(down) if have_final else None,
        "still_down": len(down) if have_final else None,
        "still_down_characters": [r["index"] for r in down] if have_final else None,
        "still_down_phases": down_phases if have_final else None,
        "started_rising": len(rising),
        "started_rising_stood": sum(have_final and _on_feet(_phase_of(r["final_phase"])) for r in rising),
    }


_RISE_GROUPS = (int(RisePhase.ROLLING), int(RisePhase.CRAWLING), int(RisePhase.LIFTING))
"""Groups of the rise's phases 0, 1 and 2 (see :func:`~crowdrise.model.phase_group`)."""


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
    write_atomic(json_path, (json.dumps({"summary": summary, "characters": records}, indent=1) + "\n").encode())
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=RECORD_FIELDS, lineterminator="\n")
    writer.writeheader()
    for r in records:
        writer.writerow({k: "" if r[k] is None else r[k] for k in RECORD_FIELDS})
    write_atomic(csv_path, buf.getvalue().encode("utf-8"))
    return json_path, csv_path
