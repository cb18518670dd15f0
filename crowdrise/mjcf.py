"""The crowdrise humanoid as MJCF (MuJoCo XML), for stepping the same body with MuJoCo as a peer.

The generated model has the same 14 bodies, collision shapes, masses and inertias (computed with newton's own
shape formulas, exactly as :meth:`crowdrise.CrowdBuilder.finalize` sets them), the same joints in the same
order with the same axes and limits, and the same PD servos: one position actuator per actuated DoF with the
crowdrise stiffness ``kp`` and torque limit, plus the crowdrise damping ``kd`` as joint damping (MuJoCo
integrates joint damping implicitly, as the XPBD solver does its drive damping). The time step is the
crowdrise solver step, ``PhysicsConfig.dt``. Used by ``benchmarks/throughput.py``; checked by
``tests/test_mjcf.py``.

Differences that remain: MuJoCo's soft contacts and soft joint limits replace XPBD's constraint projection and
the 5 mm collision skin, and MuJoCo's actuators hold fixed targets (no state machine or balance controller).
"""

from __future__ import annotations

import numpy as np

from .builder import _mass_properties, drive_gains
from .character import _FILTERED_PAIRS
from .config import DriveConfig, PhysicsConfig
from .humanoid import BODY_NAMES, DOF_NAMES, Morphology, body_parent_index, character_layout, dof_body_index

__all__ = ["humanoid_mjcf"]


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.atleast_1d(values))


def humanoid_mjcf(
    morphology: Morphology | None = None,
    *,
    physics: PhysicsConfig | None = None,
    drive: DriveConfig | None = None,
    armature: float = 0.0,
    floor: bool = True,
    model_name: str = "crowdrise_humanoid",
) -> str:
    """MJCF text of one crowdrise humanoid standing in its rest pose at the origin, facing +X.

    Args:
        morphology: Body proportions (default: the 1.75 m, 70 kg average adult).
        physics: Time step (``dt``), gravity and friction (default: :class:`~crowdrise.PhysicsConfig`).
        drive: PD tuning; gains come from :func:`crowdrise.builder.drive_gains` (default:
            :class:`~crowdrise.DriveConfig`).
        armature: Rotor inertia added to every actuated DoF [kg·m^2] (crowdrise uses none).
        floor: Add an infinite ground plane.
        model_name: The ``<mujoco model=...>`` name.

    Returns:
        The MJCF document. Bodies are named as :data:`crowdrise.BODY_NAMES`, hinge joints and actuators as
        :data:`crowdrise.DOF_NAMES` (same order); the pelvis has a free joint named ``root``.
    """
    physics = physics or PhysicsConfig()
    drive = drive or DriveConfig()
    layout = character_layout(morphology or Morphology())
    kp, kd = drive_gains(layout, drive, physics.dt)
    mass_props = _mass_properties(layout)
    parents = body_parent_index()
    dof_body = np.asarray(dof_body_index())
    children = {i: [j for j, p in enumerate(parents) if p == i] for i in range(len(BODY_NAMES))}

    def body_xml(i: int, depth: int) -> list[str]:
        pad = "  " * depth
        name = BODY_NAMES[i]
        pos = layout.body_origin[i] if parents[i] < 0 else layout.body_origin[i] - layout.body_origin[parents[i]]
        m, com, inertia, _ = mass_props[i]
        I = np.array(inertia, dtype=np.float64).reshape(3, 3)
        full = (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
        shape = layout.shapes[i]
        if shape.kind == "box":
            geom = f'type="box" size="{_fmt(shape.size)}"'
        elif shape.kind == "capsule":
            geom = f'type="capsule" size="{_fmt(shape.size[:2])}"'
        else:
            geom = f'type="sphere" size="{_fmt(shape.size[0])}"'
        lines = [f'{pad}<body name="{name}" pos="{_fmt(pos)}">']
        lines.append(f'{pad}  <inertial pos="{_fmt(com)}" mass="{m:.9g}" fullinertia="{_fmt(full)}"/>')
        if parents[i] < 0:
            lines.append(f'{pad}  <freejoint name="root"/>')
        for k in np.flatnonzero(dof_body == i):
            lines.append(
                f'{pad}  <joint name="{DOF_NAMES[k]}" type="hinge" axis="{_fmt(layout.dof_axis[k])}" '
                f'range="{layout.dof_lower[k]:.9g} {layout.dof_upper[k]:.9g}" damping="{kd[k]:.9g}" '
                f'armature="{armature:.9g}"/>'
            )
        lines.append(f'{pad}  <geom name="{name}" {geom} pos="{_fmt(shape.center)}"/>')
        for j in children[i]:
            lines.extend(body_xml(j, depth + 1))
        lines.append(f"{pad}</body>")
        return lines

    out = [f'<mujoco model="{model_name}">']
    out.append('  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>')
    out.append(f'  <option timestep="{physics.dt:.12g}" gravity="0 0 {physics.gravity:.9g}"/>')
    out.append(f'  <default><geom condim="3" friction="{physics.friction:.9g} 0.005 0.0001"/></default>')
    out.append("  <worldbody>")
    if floor:
        out.append('    <geom name="floor" type="plane" size="0 0 1"/>')
    out.extend(body_xml(0, 2))
    out.append("  </worldbody>")
    out.append("  <contact>")  # the pairs crowdrise filters (parent-child pairs MuJoCo excludes by itself)
    out.extend(f'    <exclude body1="{a}" body2="{b}"/>' for a, b in _FILTERED_PAIRS)
    out.append("  </contact>")
    out.append("  <actuator>")
    for k, name in enumerate(DOF_NAMES):
        limit = float(layout.dof_torque_limit[k])
        out.append(
            f'    <position name="{name}" joint="{name}" kp="{kp[k]:.9g}" forcerange="{-limit:.9g} {limit:.9g}"/>'
        )
    out.append("  </actuator>")
    out.append("</mujoco>")
    return "\n".join(out) + "\n"
