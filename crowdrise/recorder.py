"""Chunked, memory-bounded recording of body poses and rise phases on the device.

:class:`FrameRecorder` copies the crowd's ``body_q`` and ``phase`` into a preallocated device ring of
``chunk_frames`` frames every frame (device-to-device copies, no host synchronisation) and hands a full chunk
to its sinks as numpy arrays. A sink is a callable ``sink(frames, body_q, phase)`` or an object with a
``write_chunk(frames, body_q, phase)`` method, e.g. :class:`crowdrise.export_usd.UsdWriter`,
:class:`crowdrise.preview.PreviewWriter` or :class:`PhaseHistory`:

* ``frames``: int64 frame indices, shape (k,) (frame ``f`` is at time ``f / fps``),
* ``body_q``: body poses [m, quaternion xyzw], float32, shape (k, character_count, 14, 7),
* ``phase``: :class:`~crowdrise.model.RisePhase` values, int32, shape (k, character_count).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np
import warp as wp

from .humanoid import BODY_NAMES

__all__ = ["FrameRecorder", "PhaseHistory", "rest_body_q"]

BODY_COUNT = len(BODY_NAMES)


def _sink_callable(sink) -> Callable:
    write = getattr(sink, "write_chunk", None)
    if write is not None:
        return write
    if callable(sink):
        return sink
    raise TypeError(f"sink {sink!r} is neither callable nor has a write_chunk method")


class FrameRecorder:
    """Records every frame of a simulation into device chunks and streams full chunks to sinks.

    Args:
        model: The :class:`~crowdrise.model.CrowdModel` being simulated.
        source: A :class:`~crowdrise.CrowdSimulator` (its ``state_0`` is read each frame) or a callable
            returning the current :class:`~crowdrise.model.CrowdState`.
        chunk_frames: Frames buffered on the device before a host transfer; memory is
            ``chunk_frames × character_count × (14 × 28 + 4)`` bytes on the device.
        sinks: Chunk consumers (see the module docstring).
    """

    def __init__(self, model, source, *, chunk_frames: int = 64, sinks: Iterable = ()):
        if chunk_frames < 1:
            raise ValueError(f"chunk_frames = {chunk_frames} must be >= 1")
        self.model = model
        self.chunk_frames = int(chunk_frames)
        self._source = source
        self._sinks = [_sink_callable(s) for s in sinks]
        n = model.character_count
        self._bodies = n * BODY_COUNT
        self._q = wp.empty((self.chunk_frames, self._bodies), dtype=wp.transform, device=model.device)
        self._phase = wp.empty((self.chunk_frames, n), dtype=wp.int32, device=model.device)
        self._frames = np.zeros(self.chunk_frames, dtype=np.int64)
        self._fill = 0
        self.frames_recorded = 0
        """Total frames recorded so far."""

    def add_sink(self, sink):
        """Adds a chunk consumer (callable or object with ``write_chunk``)."""
        self._sinks.append(_sink_callable(sink))

    def _state(self):
        if callable(self._source):
            return self._source()
        return self._source.state_0

    def record(self, frame: int | None = None):
        """Copies the current poses and phases into the device chunk (no host sync).

        Args:
            frame: Frame index of the current state; default: the simulator's ``frame`` counter if the source
                has one, else the number of frames recorded so far.
        """
        if frame is None:
            frame = getattr(self._source, "frame", self.frames_recorded)
        state = self._state()
        k = self._fill
        wp.copy(self._q, state.physics.body_q, dest_offset=k * self._bodies, count=self._bodies)
        wp.copy(self._phase, state.phase, dest_offset=k * self.model.character_count, count=self.model.character_count)
        self._frames[k] = frame
        self._fill += 1
        self.frames_recorded += 1
        if self._fill == self.chunk_frames:
            self.flush()

    def __call__(self, sim=None):
        """Alias of :meth:`record`, usable as ``CrowdSimulator.run(callback=recorder)``."""
        self.record()

    def flush(self):
        """Transfers the buffered frames (if any) to the host and hands them to every sink."""
        k = self._fill
        if k == 0:
            return
        n = self.model.character_count
        body_q = self._q.numpy()[:k].reshape(k, n, BODY_COUNT, 7)
        phase = self._phase.numpy()[:k]
        if self._q.device.is_cpu:  # numpy() aliases CPU memory, which the next chunk overwrites
            body_q, phase = body_q.copy(), phase.copy()
        frames = self._frames[:k].copy()
        self._fill = 0
        for sink in self._sinks:
            sink(frames, body_q, phase)

    close = flush

    def snapshot(self) -> dict[str, np.ndarray]:
        """The frames recorded since the last chunk went to the sinks, and the frame count (host copies).

        A checkpoint keeps the partly filled chunk as it is instead of flushing it, so the sinks see the same
        chunks, and write the same outputs, whether or not the run was checkpointed or resumed."""
        k = self._fill
        n = self.model.character_count
        return {
            "frames": self._frames[:k].copy(),
            "body_q": np.array(self._q.numpy()[:k]).reshape(k, n, BODY_COUNT, 7),
            "phase": np.array(self._phase.numpy()[:k]),
            "frames_recorded": np.array(self.frames_recorded, dtype=np.int64),
        }

    def restore(self, snapshot: dict[str, np.ndarray]):
        """Refills the chunk from :meth:`snapshot`; the sinks must already hold every chunk before it."""
        frames = np.asarray(snapshot["frames"], dtype=np.int64)
        k = len(frames)
        n = self.model.character_count
        body_q = np.asarray(snapshot["body_q"], dtype=np.float32)
        phase = np.asarray(snapshot["phase"], dtype=np.int32)
        if k >= self.chunk_frames or body_q.shape != (k, n, BODY_COUNT, 7) or phase.shape != (k, n):
            raise ValueError(f"recorder snapshot of {k} frames does not fit chunks of {self.chunk_frames} × {n}")
        q = np.zeros((self.chunk_frames, self._bodies, 7), dtype=np.float32)
        q[:k] = body_q.reshape(k, self._bodies, 7)
        ph = np.zeros((self.chunk_frames, n), dtype=np.int32)
        ph[:k] = phase
        self._q.assign(q)
        self._phase.assign(ph)
        self._frames[:] = 0
        self._frames[:k] = frames
        self._fill = k
        self.frames_recorded = int(snapshot["frames_recorded"])


class PhaseHistory:
    """Sink keeping the phase of every character at every recorded frame (int8, for plots and reports)."""

    def __init__(self):
        self._frames: list[np.ndarray] = []
        self._phases: list[np.ndarray] = []

    def write_chunk(self, frames: np.ndarray, body_q: np.ndarray, phase: np.ndarray):
        """Appends one chunk (``body_q`` is ignored)."""
        self._frames.append(np.asarray(frames, dtype=np.int64).copy())
        self._phases.append(np.asarray(phase, dtype=np.int8).copy())

    @property
    def frames(self) -> np.ndarray:
        """Recorded frame indices, shape (frames,)."""
        return np.concatenate(self._frames) if self._frames else np.zeros(0, dtype=np.int64)

    @property
    def phases(self) -> np.ndarray:
        """Phase per frame and character, shape (frames, character_count)."""
        return np.concatenate(self._phases) if self._phases else np.zeros((0, 0), dtype=np.int8)


def rest_body_q(model, positions: np.ndarray | None = None) -> np.ndarray:
    """Rest-pose body transforms of every character (identity rotations), shape (character_count, 14, 7).

    Args:
        model: A :class:`~crowdrise.model.CrowdModel` (only ``layouts`` and ``character_count`` are used).
        positions: Ground positions (x, y) per character [m], shape (character_count, 2); default: a row along
            X, 1.5 m apart.
    """
    n = model.character_count
    if positions is None:
        positions = np.stack([np.arange(n) * 1.5, np.zeros(n)], axis=1)
    q = np.zeros((n, BODY_COUNT, 7), dtype=np.float32)
    for c, layout in enumerate(model.layouts):
        q[c, :, 0:3] = layout.body_origin
        q[c, :, 0] += positions[c][0]
        q[c, :, 1] += positions[c][1]
        q[c, :, 6] = 1.0
    return q
