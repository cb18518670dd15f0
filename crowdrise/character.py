"""Turns a :class:`~crowdrise.humanoid.CharacterLayout` into a newton articulation."""

from __future__ import annotations

import newton
import numpy as np
import warp as wp

from .humanoid import BODY_NAMES, CharacterLayout, body_parent_index, dof_body_index

__all__ = ["ContactMaterial", "add_character_articulation"]

# Pairs that overlap in the rest pose or sit across one short link; colliding them would fight the joints.
_FILTERED_PAIRS = (
    ("pelvis", "chest"),
    ("pelvis", "thigh_l"),
    ("pelvis", "thigh_r"),
    ("abdomen", "thigh_l"),
    ("abdomen", "thigh_r"),
    ("abdomen", "head"),
    ("abdomen", "upper_arm_l"),
    ("abdomen", "upper_arm_r"),
    ("chest", "upper_arm_l"),
    ("chest", "upper_arm_r"),
    ("chest", "forearm_l"),
    ("chest", "forearm_r"),
    ("head", "upper_arm_l"),
    ("head", "upper_arm_r"),
    ("thigh_l", "thigh_r"),
)


class ContactMaterial:
    """Contact parameters shared by every character shape."""

    def __init__(
        self, *, mu: float = 1.0, ke: float = 2.0e4, kd: float = 500.0, margin: float = 0.05, skin: float = 0.005
    ):
        self.mu = mu
        """Coulomb friction coefficient [1]."""
        self.ke = ke
        """Contact stiffness [N/m] (penalty solvers only)."""
        self.kd = kd
        """Contact damping [N·s/m] (penalty solvers only)."""
        self.margin = margin
        """Contact detection gap [m]: contacts closer than this are found ahead of time, so a body that
        falls fast between two collision passes (one per frame) does not sink in before it is caught."""
        self.skin = skin
        """Collision skin [m]: contacts resolve this far outside the shape, which keeps fast impacts (~7 mm
        of travel per step at 4 m/s) from sinking the visible geometry into the ground."""


def add_character_articulation(
    builder: newton.ModelBuilder,
    layout: CharacterLayout,
    *,
    material: ContactMaterial,
    drive_ke: np.ndarray,
    drive_kd: np.ndarray,
    label: str = "character",
) -> int:
    """Adds one character (a free-floating articulation) to ``builder`` in its rest pose at the origin.

    Args:
        builder: Target builder.
        layout: Geometry and joints of the character.
        material: Contact material of its shapes.
        drive_ke: Solver-side drive stiffness per actuated DoF [N·m/rad], shape (dof_count,). crowdrise
            applies its PD spring as joint torques, so this is zero.
        drive_kd: Solver-side (implicit) joint damping per actuated DoF [N·m·s/rad], shape (dof_count,).
        label: Label prefix for bodies and joints.

    Returns:
        Index of the root (pelvis) body.
    """
    parents = body_parent_index()
    dof_body = dof_body_index()
    bodies = []
    joints = []
    shapes = []
    for i, name in enumerate(BODY_NAMES):
        origin = layout.body_origin[i]
        body = builder.add_link(xform=wp.transform(wp.vec3(*origin), wp.quat_identity()), label=f"{label}/{name}")
        bodies.append(body)
        shape = layout.shapes[i]
        cfg = newton.ModelBuilder.ShapeConfig(
            density=shape.density,
            mu=material.mu,
            ke=material.ke,
            kd=material.kd,
            gap=material.margin,
            margin=material.skin,
        )
        xform = wp.transform(wp.vec3(*shape.center), wp.quat_identity())
        if shape.kind == "box":
            s = builder.add_shape_box(body, xform=xform, hx=shape.size[0], hy=shape.size[1], hz=shape.size[2], cfg=cfg)
        elif shape.kind == "capsule":
            s = builder.add_shape_capsule(body, xform=xform, radius=shape.size[0], half_height=shape.size[1], cfg=cfg)
        else:
            s = builder.add_shape_sphere(body, xform=xform, radius=shape.size[0], cfg=cfg)
        shapes.append(s)
        if parents[i] < 0:
            joints.append(builder.add_joint_free(body, label=f"{label}/root"))
            continue
        p = parents[i]
        offset = origin - layout.body_origin[p]
        axes = []
        for k in np.flatnonzero(np.asarray(dof_body) == i):
            axes.append(
                newton.ModelBuilder.JointDofConfig(
                    axis=wp.vec3(*layout.dof_axis[k]),
                    limit_lower=float(layout.dof_lower[k]),
                    limit_upper=float(layout.dof_upper[k]),
                    target_q=0.0,
                    target_ke=float(drive_ke[k]),
                    target_kd=float(drive_kd[k]),
                    effort_limit=float(layout.dof_torque_limit[k]),
                )
            )
        joints.append(
            builder.add_joint_d6(
                bodies[p],
                body,
                angular_axes=axes,
                parent_xform=wp.transform(wp.vec3(*offset), wp.quat_identity()),
                child_xform=wp.transform_identity(),
                label=f"{label}/{name}",
            )
        )
    builder.add_articulation(joints, label=label)
    index = dict(zip(BODY_NAMES, shapes, strict=True))
    for a, b in _FILTERED_PAIRS:
        builder.add_shape_collision_filter_pair(index[a], index[b])
    return bodies[0]
