"""Resumable runs: checkpoints of a crowd simulation and of the frames recorded so far, in the run's output directory.

``crowdrise run`` keeps, in ``DIR/checkpoint/``:

* ``run.json``: the run's settings (scene and overrides) and fingerprints of the scene, the code and the built
  model, written once when the run starts, so ``crowdrise run --resume DIR`` needs no other flags and refuses a
  resume that would not continue the same run;
* ``state.npz``: the latest checkpoint: every device array that carries over from one frame into the next
  (:meth:`crowdrise.CrowdSimulator.save_state`), the frame counter and the recorder's partly filled chunk;
* ``frames/NNNNNN.npz``: each chunk of recorded frames the outputs have been handed so far (poses only when a
  USD or preview is written). A resume replays them into fresh writers, which then produce exactly what an
  uninterrupted run writes: the USD, the preview and the phase plots are built from the same chunks.

Every file is written atomically (temporary file, fsync, ``os.replace``): a kill at any moment leaves the
previous checkpoint intact. The directory is removed when the run completes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
import os
import platform
import re
import shutil
import uuid
from collections.abc import Callable, Iterable, Iterator
from importlib import metadata
from pathlib import Path

import numpy as np

from .atomic import write_atomic

__all__ = [
    "CHECKPOINT_DIR",
    "CheckpointError",
    "FrameJournal",
    "RunCheckpoint",
    "code_fingerprint",
    "model_fingerprint",
    "remove_stale_temp_files",
    "scene_fingerprint",
]

CHECKPOINT_DIR = "checkpoint"
"""Name of the checkpoint directory inside a run's output directory."""
FORMAT = 1
"""Version of the checkpoint layout; a checkpoint of another version is refused."""
_VERSIONED = ("warp-lang", "newton", "numpy", "usd-core", "mujoco", "mujoco-warp")
_TEMP_FILE = re.compile(r"^\..+\.tmp(\.[A-Za-z0-9]+)?$")


class CheckpointError(Exception):
    """A checkpoint that is missing, unreadable or does not belong to this scene / code (user-facing)."""


# ---------------------------------------------------------------------------------------------- atomic files
def _save_npz(path: Path, arrays: dict[str, np.ndarray]):
    write_atomic(path, lambda f: np.savez(f, **arrays))


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def remove_stale_temp_files(directory: str | os.PathLike) -> int:
    """Removes the temporary files (``.<name>.<id>.tmp[.ext]``) that writers killed mid-write left in ``directory``;
    returns how many."""
    removed = 0
    for p in Path(directory).iterdir():
        if p.is_file() and _TEMP_FILE.match(p.name):
            p.unlink(missing_ok=True)
            removed += 1
    return removed


# ---------------------------------------------------------------------------------------------- fingerprints
def _source_files() -> dict[str, Path]:
    roots = {"crowdrise": Path(__file__).resolve().parent}
    spec = importlib.util.find_spec("crowdrise.kernels")
    if spec is not None and spec.origin:
        roots["crowdrise/kernels"] = Path(spec.origin).resolve().parent
    files = {}
    for prefix, root in roots.items():
        for p in sorted(root.glob("*.py")) + sorted((root / "data").glob("*")):
            if p.is_file():
                files[f"{prefix}/{p.relative_to(root).as_posix()}"] = p
    return files


def code_fingerprint() -> dict:
    """SHA-256 of every source and data file of crowdrise (and its kernels), and the versions of the libraries
    that step and write the crowd: a resume with other code would not continue the same run."""
    files = {name: hashlib.sha256(p.read_bytes()).hexdigest() for name, p in _source_files().items()}
    versions = {}
    for dist in _VERSIONED:
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = None
    versions["python"] = platform.python_version()
    return {"files": files, "versions": versions}


def scene_fingerprint(scene) -> str:
    """SHA-256 of a parsed scene's values (comments, formatting and the file's location do not count)."""
    return hashlib.sha256(repr(dataclasses.replace(scene, path="")).encode()).hexdigest()


def model_fingerprint(model) -> str:
    """SHA-256 of every array of a freshly built :class:`~crowdrise.model.CrowdModel` and its newton model (taken
    before the first step: quarantine writes some). Pointer arrays (uint64) differ from process to process and
    are left out."""
    import warp as wp

    h = hashlib.sha256(f"characters={model.character_count}".encode())
    for prefix, obj in (("crowd", model), ("physics", model.physics)):
        for name, value in sorted(vars(obj).items()):
            if not isinstance(value, wp.array) or value.dtype == wp.uint64:
                continue
            a = np.ascontiguousarray(value.numpy())
            h.update(f"{prefix}.{name}:{a.dtype.str}:{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------- recorded frames
class FrameJournal:
    """A :class:`~crowdrise.recorder.FrameRecorder` sink that stores every chunk in ``directory`` (one ``.npz`` each,
    numbered from ``start``), for replay into fresh output writers on resume.

    Args:
        directory: Where the chunk files go (created if missing); files numbered ``start`` or above are removed.
        poses: Store the body poses too (the USD and preview need them; the phase history does not).
        start: Number of the first chunk written (the chunks before it are already stored).
    """

    def __init__(self, directory: str | os.PathLike, *, poses: bool, start: int = 0):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.poses = bool(poses)
        self.chunks = int(start)
        """Chunks stored so far."""
        for p in self.directory.glob("*.npz"):  # chunks from past the checkpoint that is resumed
            if p.stem.isdigit() and int(p.stem) >= self.chunks:
                p.unlink()

    def _path(self, i: int) -> Path:
        return self.directory / f"{i:06d}.npz"

    def write_chunk(self, frames: np.ndarray, body_q: np.ndarray, phase: np.ndarray):
        """Stores one chunk (a recorder sink)."""
        arrays = {"frames": np.asarray(frames, dtype=np.int64), "phase": np.asarray(phase, dtype=np.int32)}
        if self.poses:
            arrays["body_q"] = np.asarray(body_q, dtype=np.float32)
        _save_npz(self._path(self.chunks), arrays)
        self.chunks += 1

    def read(self, count: int, character_count: int) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The first ``count`` stored chunks as ``(frames, body_q, phase)`` (``body_q`` reads as zeros when poses
        were not stored)."""
        for i in range(count):
            path = self._path(i)
            try:
                z = _load_npz(path)
            except Exception as e:  # missing, truncated or not a zip: the same for a user
                raise CheckpointError(f"cannot read the recorded frames {path}: {e}") from None
            frames, phase = z["frames"], z["phase"]
            body_q = z.get("body_q")
            if body_q is None:
                body_q = np.broadcast_to(np.float32(0.0), (len(frames), character_count, 14, 7))
            yield frames, body_q, phase


# ---------------------------------------------------------------------------------------------- the checkpoint
class RunCheckpoint:
    """The checkpoint directory of one run: its settings, its latest state and its recorded frames.

    Create one with :meth:`start` (a new run) or :meth:`open` (a resume).
    """

    def __init__(self, directory: Path, manifest: dict):
        self.directory = directory
        self.manifest = manifest
        self.saved_frame: int | None = None
        """Frame of the last checkpoint this process wrote or loaded."""

    @property
    def settings(self) -> dict:
        """The run's settings as given to :meth:`start`."""
        return self.manifest["settings"]

    @property
    def state_path(self) -> Path:
        return self.directory / "state.npz"

    # ------------------------------------------------------------------ create / open / remove
    @staticmethod
    def path(out_dir: str | os.PathLike) -> Path:
        """The checkpoint directory of the run in ``out_dir``."""
        return Path(out_dir) / CHECKPOINT_DIR

    @classmethod
    def start(cls, out_dir, settings: dict, scene, model_fp: str, *, poses: bool) -> RunCheckpoint:
        """Starts the checkpoint of a new run in ``out_dir`` (an earlier run's checkpoint there is discarded).

        Args:
            out_dir: The run's output directory.
            settings: JSON-serialisable run settings (scene, overrides), returned by :attr:`settings` on resume.
            scene: The loaded :class:`~crowdrise.scene.Scene`.
            model_fp: :func:`model_fingerprint` of the freshly built model.
            poses: Whether the recorded frames keep body poses (a USD or preview is written).
        """
        directory = cls.path(out_dir)
        cls.discard(out_dir)
        directory.mkdir(parents=True)
        text = Path(scene.path).read_text(encoding="utf-8") if os.path.isfile(scene.path) else None
        manifest = {
            "format": FORMAT,
            "run_id": uuid.uuid4().hex,
            "settings": settings,
            "scene": {"file": scene.path, "name": scene.name, "text": text, "fingerprint": scene_fingerprint(scene)},
            "code": code_fingerprint(),
            "model": model_fp,
            "poses": bool(poses),
        }
        write_atomic(directory / "run.json", lambda f: f.write((json.dumps(manifest, indent=1) + "\n").encode()))
        return cls(directory, manifest)

    @classmethod
    def open(cls, out_dir) -> RunCheckpoint:
        """Opens the checkpoint of the run in ``out_dir`` for a resume; :class:`CheckpointError` if there is none."""
        directory = cls.path(out_dir)
        path = directory / "run.json"
        if not path.is_file():
            if (Path(out_dir) / "metrics.json").is_file() or (Path(out_dir) / "profile.json").is_file():
                why = "the run there has finished (its checkpoint is removed when a run completes)"
            elif not Path(out_dir).is_dir():
                why = "the directory does not exist"
            else:
                why = "it holds no run that checkpoints (--checkpoint-every 0, or not a crowdrise output directory)"
            raise CheckpointError(f"cannot resume {out_dir}: no checkpoint ({path}): {why}")
        try:
            manifest = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise CheckpointError(f"cannot read the checkpoint {path}: {e}") from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            found = manifest.get("format") if isinstance(manifest, dict) else None
            raise CheckpointError(
                f"{path}: checkpoint format {found!r}, this crowdrise reads format {FORMAT}; start the run again"
            )
        return cls(directory, manifest)

    @classmethod
    def discard(cls, out_dir) -> bool:
        """Removes the checkpoint in ``out_dir``, if any; returns whether there was one."""
        directory = cls.path(out_dir)
        if not directory.exists():
            return False
        shutil.rmtree(directory)
        return True

    def remove(self):
        """Removes this checkpoint (the run completed)."""
        shutil.rmtree(self.directory, ignore_errors=True)

    # ------------------------------------------------------------------ resume checks
    def scene_text(self) -> str | None:
        """The scene file's text as it was when the run started (``None`` for a packaged scene)."""
        return self.manifest["scene"]["text"]

    def check_code(self):
        """Refuses a resume with other crowdrise code or library versions than the run started with."""
        saved, now = self.manifest["code"], code_fingerprint()
        changed = sorted(
            name
            for name in set(saved["files"]) | set(now["files"])
            if saved["files"].get(name) != now["files"].get(name)
        )
        versions = [
            f"{k} {saved['versions'].get(k)} -> {now['versions'].get(k)}"
            for k in sorted(set(saved["versions"]) | set(now["versions"]))
            if saved["versions"].get(k) != now["versions"].get(k)
        ]
        if changed or versions:
            what = ", ".join(versions + changed[:12]) + (f", … ({len(changed) - 12} more)" if len(changed) > 12 else "")
            raise CheckpointError(
                f"cannot resume {self.directory.parent}: the code differs from the run's ({what}), so the rest of "
                "the run would not match the part already simulated; restore that code, or start the run again "
                "without --resume"
            )

    def check_scene(self, scene):
        """Refuses a resume whose scene's values differ from the run's."""
        if scene_fingerprint(scene) != self.manifest["scene"]["fingerprint"]:
            raise CheckpointError(
                f"cannot resume {self.directory.parent}: the scene {self.manifest['scene']['file']} has changed since "
                "the run started; restore it, or start the run again without --resume"
            )

    def check_model(self, model_fp: str):
        """Refuses a resume whose rebuilt model differs from the run's (e.g. a parameter file it reads changed)."""
        if model_fp != self.manifest["model"]:
            raise CheckpointError(
                f"cannot resume {self.directory.parent}: the crowd built from the scene differs from the run's (a file "
                "the scene or the rise parameters read may have changed); start the run again without --resume"
            )

    # ------------------------------------------------------------------ state
    def load(self) -> dict[str, np.ndarray] | None:
        """The latest checkpoint's arrays, or ``None`` if the run stopped before its first checkpoint."""
        if not self.state_path.is_file():
            return None
        try:
            arrays = _load_npz(self.state_path)
        except Exception as e:  # truncated or not a zip: the same for a user
            raise CheckpointError(f"cannot read the checkpoint {self.state_path}: {e}") from None
        if str(arrays.get("run_id")) != self.manifest["run_id"]:
            raise CheckpointError(f"{self.state_path} belongs to another run than {self.directory / 'run.json'}")
        if "sim/frame" not in arrays or "journal_chunks" not in arrays:
            raise CheckpointError(f"{self.state_path} is not a complete checkpoint")
        self.saved_frame = int(arrays["sim/frame"])
        return arrays

    def journal(self, saved: dict[str, np.ndarray] | None = None) -> FrameJournal:
        """The recorded-frames sink, continuing after the chunks that ``saved`` (from :meth:`load`) covers."""
        start = 0 if saved is None else int(saved["journal_chunks"])
        return FrameJournal(self.directory / "frames", poses=self.manifest["poses"], start=start)

    def replay(self, saved: dict[str, np.ndarray], journal: FrameJournal, sinks: Iterable[Callable], model) -> int:
        """Hands the chunks recorded up to the checkpoint to ``sinks`` and refills the recorder's chunk; returns
        the number of frames replayed."""
        frames = 0
        sinks = list(sinks)
        for chunk in journal.read(int(saved["journal_chunks"]), model.character_count):
            for sink in sinks:
                sink(*chunk)
            frames += len(chunk[0])
        return frames

    def save(self, sim, recorder, journal: FrameJournal):
        """Writes a checkpoint of ``sim`` and ``recorder`` (between frames) over the previous one."""
        arrays = {f"sim/{k}": v for k, v in sim.save_state().items()}
        arrays.update({f"recorder/{k}": v for k, v in recorder.snapshot().items()})
        arrays["journal_chunks"] = np.array(journal.chunks, dtype=np.int64)
        arrays["run_id"] = np.array(self.manifest["run_id"])
        _save_npz(self.state_path, arrays)
        self.saved_frame = sim.frame

    @staticmethod
    def sim_state(saved: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The simulator's part of a loaded checkpoint (for :meth:`crowdrise.CrowdSimulator.load_state`)."""
        return {k[len("sim/") :]: v for k, v in saved.items() if k.startswith("sim/")}

    @staticmethod
    def recorder_state(saved: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The recorder's part of a loaded checkpoint (for :meth:`crowdrise.recorder.FrameRecorder.restore`)."""
        return {k[len("recorder/") :]: v for k, v in saved.items() if k.startswith("recorder/")}
