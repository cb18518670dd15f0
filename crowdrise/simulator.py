"""Steps a crowd: perturbations, the per-character state machine and controller, and the physics solver."""

from __future__ import annotations

import newton
import numpy as np
import warp as wp

from .kernels import apply_events, freeze_quarantined, update_characters
from .model import METRIC_NAMES, CrowdModel, CrowdState, RisePhase

__all__ = ["CrowdSimulator"]

_MODEL_WRITES = ("body_flags", "body_inv_mass", "body_inv_inertia")
"""newton model arrays the simulation writes after finalize (quarantine, see
:func:`~crowdrise.kernels.freeze_quarantined`): part of a checkpoint."""

_MUJOCO_DATA = (
    "time",
    "qpos",
    "qvel",
    "act",
    "qacc_warmstart",
    "ctrl",
    "qfrc_applied",
    "xfrc_applied",
    "mocap_pos",
    "mocap_quat",
    "eq_active",
)
"""MuJoCo Warp data that persists from one solver step into the next (warm start, applied inputs)."""


def _device_arrays(prefix: str, obj) -> dict[str, wp.array]:
    """The warp arrays held by ``obj``'s attributes, keyed ``prefix + attribute``."""
    return {prefix + k: v for k, v in sorted(vars(obj).items()) if isinstance(v, wp.array)}


def _make_solver(model: CrowdModel):
    cfg = model.physics_config
    if cfg.solver == "xpbd":
        # deterministic: ordered per-body gathers instead of atomics (bit-identical reruns on one GPU model)
        mode = wp.DeterministicMode.RUN_TO_RUN if cfg.deterministic else None
        return newton.solvers.SolverXPBD(model.physics, iterations=cfg.iterations, deterministic=mode)
    if cfg.solver == "mujoco":
        cpu = not model.device.is_cuda
        if cpu and not cfg.shared_world and model.character_count > 1:
            raise ValueError(
                "solver 'mujoco' on the CPU steps only the first of several separate worlds; "
                "use physics.shared_world = true or the xpbd solver"
            )
        return newton.solvers.SolverMuJoCo(model.physics, use_mujoco_cpu=cpu, disable_contacts=False)
    raise ValueError(f"unknown solver {cfg.solver!r}")


class CrowdSimulator:
    """Owns the solver, the collision pipeline, two :class:`CrowdState` buffers and the control.

    Call :meth:`step_frame` once per frame; on CUDA the frame's substeps are captured into a CUDA graph on
    the first call and replayed afterwards. Nothing inside a frame synchronises with the host.
    """

    def __init__(self, model: CrowdModel, *, use_graph: bool | None = None):
        self.model = model
        self.state_0: CrowdState = model.state()
        self.state_1: CrowdState = model.state()
        self.state_1.rise = self.state_0.rise  # controller memory is shared (updated in place per character)
        self.control = model.control()
        # PD targets start at the spawn pose (they move at a bounded rate from there)
        q = self.state_0.physics.joint_q.numpy().reshape(model.character_count, -1)[:, 7 : 7 + model.dof_count]
        self.control.dof_target.assign(q.astype(np.float32))
        newton.eval_fk(model.physics, model.physics.joint_q, model.physics.joint_qd, self.state_0.physics)
        self.state_1.physics.assign(self.state_0.physics)
        self.solver = _make_solver(model)
        self._uses_newton_contacts = model.physics_config.solver == "xpbd"
        self.pipeline = None
        self.contacts = None
        if self._uses_newton_contacts:
            n = model.character_count
            shapes = model.physics.shape_count
            # newton sizes SAP's candidate-pair buffer for the all-pairs worst case, N(N-1)/2 per world: 6.6 GB at
            # 1,024 characters in one world (measured OOM on an H100). A body overlaps its own neighbours and a few
            # touching characters' bodies, so 64 candidates per shape is ample; overflow is reported by newton.
            pairs_max = 64 * shapes if model.physics_config.shared_world and n > 1 else None
            self.pipeline = newton.CollisionPipeline(
                model.physics,
                broad_phase="sap",
                rigid_contact_max=model.physics_config.rigid_contact_max or 128 * n,
                shape_pairs_max=pairs_max,
                deterministic=model.physics_config.deterministic,  # contacts sorted after the narrow phase
            )
            self.contacts = self.pipeline.contacts()
        self.frame = 0
        self.use_graph = model.device.is_cuda if use_graph is None else bool(use_graph and model.device.is_cuda)
        self._graph = None
        if model.physics_config.substeps % 2 == 1:
            # The frame must end in state_0 so a captured graph replays with the same buffers.
            raise ValueError("physics.substeps must be even (double-buffered graph capture)")

    @property
    def state(self) -> CrowdState:
        """The current state (valid between frames)."""
        return self.state_0

    @property
    def time(self) -> float:
        """Simulation time [s] (host-side frame count × frame time; no device sync)."""
        return self.frame / self.model.physics_config.fps

    def _simulate_frame(self):
        model = self.model
        dt = model.dt
        # characters quarantined during the last frame leave the scene before this frame's contacts are found
        freeze_quarantined(model, self.state_0, self.state_0, park=True)
        if self.pipeline is not None:
            self.pipeline.collide(self.state_0.physics, self.contacts)
        for _ in range(model.physics_config.substeps):
            s_in, s_out = self.state_0, self.state_1
            s_in.physics.clear_forces()
            apply_events(model, s_in, self.control)
            newton.eval_ik(model.physics, s_in.physics, s_in.physics.joint_q, s_in.physics.joint_qd)
            update_characters(model, s_in, s_out, self.control)
            freeze_quarantined(model, s_out, s_in)
            self.solver.step(s_in.physics, s_out.physics, self.control.physics, self.contacts, dt)
            self.state_0, self.state_1 = s_out, s_in

    def step_frame(self):
        """Advances the crowd by one frame (``substeps`` solver steps)."""
        if self.use_graph:
            if self._graph is None:
                with wp.ScopedCapture(device=self.model.device) as capture:
                    self._simulate_frame()
                self._graph = capture.graph
            wp.capture_launch(self._graph)
        else:
            self._simulate_frame()
        self.frame += 1

    def run(self, seconds: float, *, callback=None):
        """Runs for ``seconds``; ``callback(sim)`` is called after every frame."""
        frames = round(seconds * self.model.physics_config.fps)
        for _ in range(frames):
            self.step_frame()
            if callback is not None:
                callback(self)

    # ------------------------------------------------------------------ checkpoints
    def _persistent_arrays(self) -> dict[str, wp.array]:
        """Every device array whose content carries over from one frame into the next, by a stable name.

        Both state buffers are included, not only the current one: a substep that read what the other buffer
        held would otherwise resume differently, and the second buffer costs as little as the first. The
        collision pipeline's contacts are not: they are found again from ``state_0`` at the start of each frame.
        """
        arrays: dict[str, wp.array] = {}
        for i, state in enumerate((self.state_0, self.state_1)):
            arrays.update(_device_arrays(f"state_{i}/", state))
            arrays.update(_device_arrays(f"state_{i}/physics/", state.physics))
        arrays.update(_device_arrays("rise/", self.state_0.rise))
        arrays.update(_device_arrays("control/", self.control))
        arrays.update(_device_arrays("control/physics/", self.control.physics))
        for name in _MODEL_WRITES:
            arrays[f"model/{name}"] = getattr(self.model.physics, name)
        # solver-owned arrays computed at construction and reused by every step (XPBD: effective inverse masses)
        arrays.update(_device_arrays("solver/", self.solver))
        mjw_data = getattr(self.solver, "mjw_data", None)
        if mjw_data is not None and not getattr(self.solver, "use_mujoco_cpu", False):
            for name in _MUJOCO_DATA:
                value = getattr(mjw_data, name, None)
                if isinstance(value, wp.array):
                    arrays[f"solver/mjw_data/{name}"] = value
        return arrays

    def save_state(self) -> dict[str, np.ndarray]:
        """Everything that determines the rest of the run, as host arrays by name; call between frames.

        :meth:`load_state` on a simulator of the same model (built afresh from the same scene) continues the
        run from here; on the CPU the continuation is bit-identical to never having stopped.
        """
        out = {k: np.array(v.numpy(), copy=True) for k, v in self._persistent_arrays().items()}
        out["frame"] = np.array(self.frame, dtype=np.int64)
        mj_data = getattr(self.solver, "mj_data", None)
        if getattr(self.solver, "use_mujoco_cpu", False) and mj_data is not None:
            import mujoco

            spec = mujoco.mjtState.mjSTATE_INTEGRATION
            buf = np.empty(mujoco.mj_stateSize(self.solver.mj_model, spec), dtype=np.float64)
            mujoco.mj_getState(self.solver.mj_model, mj_data, buf, spec)
            out["solver/mj_state"] = buf
        if hasattr(self.solver, "_step"):  # MuJoCo's step counter (its data-sync interval)
            out["solver/step"] = np.array(self.solver._step, dtype=np.int64)
        return out

    def load_state(self, saved: dict[str, np.ndarray]):
        """Restores what :meth:`save_state` returned (into the existing device arrays, so a captured CUDA graph
        stays valid). Raises ``ValueError`` if the arrays do not fit this simulator's model."""
        arrays = self._persistent_arrays()
        extra = {"frame", "solver/mj_state", "solver/step"}
        missing = sorted(set(arrays) - set(saved))
        unknown = sorted(set(saved) - set(arrays) - extra)
        if missing or unknown:
            raise ValueError(f"the checkpoint does not fit this simulator: missing {missing}, unexpected {unknown}")
        for name, arr in arrays.items():
            value = np.asarray(saved[name])
            host = arr.numpy()
            if value.shape != host.shape or value.dtype != host.dtype:
                got, want = f"{value.dtype}{list(value.shape)}", f"{host.dtype}{list(host.shape)}"
                raise ValueError(f"checkpoint array {name}: {got}, expected {want}")
        for name, arr in arrays.items():
            arr.assign(np.ascontiguousarray(saved[name]))
        if "solver/mj_state" in saved:
            import mujoco

            spec = mujoco.mjtState.mjSTATE_INTEGRATION
            mujoco.mj_setState(self.solver.mj_model, self.solver.mj_data, np.asarray(saved["solver/mj_state"]), spec)
        if "solver/step" in saved:
            self.solver._step = int(saved["solver/step"])
        self.frame = int(saved["frame"])

    # ------------------------------------------------------------------ host readbacks (sync)
    def phases(self) -> np.ndarray:
        """Current :class:`RisePhase` per character (host copy), shape (character_count,)."""
        return self.state_0.phase.numpy()

    def phase_counts(self) -> dict[str, int]:
        """How many characters are in each phase."""
        ph = self.phases()
        return {p.name: int((ph == p).sum()) for p in RisePhase if p != RisePhase.NONE}

    def metrics(self) -> dict[str, np.ndarray]:
        """Per-character metrics (host copies) keyed by :data:`~crowdrise.model.METRIC_NAMES`."""
        m = self.state_0.metrics.numpy()
        return {name: m[:, i] for i, name in enumerate(METRIC_NAMES)}

    def body_transforms(self) -> np.ndarray:
        """Body poses [m, quat xyzw], shape (character_count, body_count, 7)."""
        return self.state_0.physics.body_q.numpy().reshape(self.model.character_count, CrowdModel.body_count, 7)
