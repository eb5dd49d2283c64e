"""UR5 (CB3) forward and closed-form inverse kinematics in ``jax.numpy``.

All functions are pure, jit- and vmap-able, and accept NumPy arrays too. Frames follow the UR5
standard DH table: ``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; frame 6 is the flange. The
striking tip sits ``TOOL_OFFSET`` metres along the flange's z axis. ``models/ur5_table.xml`` is
built from the same table, and a test checks that its ``tip`` site agrees with :func:`tip_position`.

The inverse kinematics follows the classic closed-form decomposition of the UR geometry (shoulder
angle from the wrist centre, wrist-2 from the flange height in frame 1, wrist-3 from the
orientation, then a planar two-link problem for shoulder-lift and elbow). Of its eight solutions
one fixed branch is returned (``BRANCH``: elbow up, wrist down for a tip pointing at the table),
so a continuous tip path gives a continuous joint path. Targets outside the workspace are reported
through a boolean, never clipped silently.
"""

from __future__ import annotations

import jax.numpy as jnp

DH_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
DH_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
DH_ALPHA = (jnp.pi / 2, 0.0, 0.0, jnp.pi / 2, -jnp.pi / 2, 0.0)

# Where the model puts the arm: base frame position in the table frame (no rotation) and the
# tip's distance from the flange along the flange z axis (closed two-finger gripper).
BASE_POSITION = (0.0, -0.42, 0.0)
TOOL_OFFSET = 0.15

# Joint limits of the model (UR5: +-2 pi on every joint; the elbow is kept to +-pi so that the
# upper arm and forearm cannot fold through each other).
JOINT_LOWER = (-2 * jnp.pi, -2 * jnp.pi, -jnp.pi, -2 * jnp.pi, -2 * jnp.pi, -2 * jnp.pi)
JOINT_UPPER = (2 * jnp.pi, 2 * jnp.pi, jnp.pi, 2 * jnp.pi, 2 * jnp.pi, 2 * jnp.pi)

# Signs choosing one of the eight closed-form solutions: shoulder, wrist (q5) and elbow (q3).
# With the base beside the table this is the elbow-up, wrist-down posture over the whole table.
BRANCH = (-1.0, 1.0, -1.0)


def _dh_transform(theta, d, a, alpha):
    ct, st = jnp.cos(theta), jnp.sin(theta)
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    zero, one = jnp.zeros_like(theta), jnp.ones_like(theta)
    return jnp.stack(
        [
            jnp.stack([ct, -st * ca, st * sa, a * ct], -1),
            jnp.stack([st, ct * ca, -ct * sa, a * st], -1),
            jnp.stack([zero, sa * one, ca * one, d * one], -1),
            jnp.stack([zero, zero, zero, one], -1),
        ],
        -2,
    )


def _link_transforms(q):
    q = jnp.asarray(q, jnp.float32)
    return [_dh_transform(q[..., i], DH_D[i], DH_A[i], DH_ALPHA[i]) for i in range(6)]


def flange_pose(q):
    """Pose of the flange (DH frame 6) in the base frame, [..., 4, 4], for joints q [..., 6]."""
    pose = None
    for t in _link_transforms(q):
        pose = t if pose is None else pose @ t
    return pose


def tip_position(q, base_position=BASE_POSITION, tool_offset=TOOL_OFFSET):
    """Tip position in the table frame, [..., 3], for joint angles q [..., 6]."""
    pose = flange_pose(q)
    tip = pose[..., :3, 3] + tool_offset * pose[..., :3, 2]
    return tip + jnp.asarray(base_position, jnp.float32)


def downward_tool_rotation(yaw):
    """Rotation whose z axis points down (-z) and whose x axis has heading ``yaw``, [..., 3, 3]."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    zero = jnp.zeros_like(c)
    x_axis = jnp.stack([c, s, zero], -1)
    y_axis = jnp.stack([s, -c, zero], -1)
    z_axis = jnp.stack([zero, zero, zero - 1.0], -1)
    return jnp.stack([x_axis, y_axis, z_axis], -1)


def tool_yaw_for(tip_xy, base_position=BASE_POSITION):
    """Tool heading used for a downward tip at ``tip_xy``: radial from the base.

    The tip is a sphere, so its heading is free; tying it to the radial direction keeps the wrist
    joints nearly still while the shoulder pans, and makes it a smooth function of the position.
    """
    tip_xy = jnp.asarray(tip_xy, jnp.float32)
    return jnp.arctan2(tip_xy[..., 1] - base_position[1], tip_xy[..., 0] - base_position[0])


def _safe_acos(x):
    return jnp.arccos(jnp.clip(x, -1.0, 1.0))


def inverse_kinematics(flange, branch=BRANCH):
    """Joint angles [..., 6] placing the flange at the base-frame pose ``flange`` [..., 4, 4].

    Returns ``(q, reachable)``: ``reachable`` is False where the pose is outside the workspace
    (a closed-form step has no real solution) or at a wrist singularity.
    """
    shoulder_sign, wrist_sign, elbow_sign = branch
    d1, _, _, d4, d5, d6 = DH_D
    a2, a3 = DH_A[1], DH_A[2]
    rot, pos = flange[..., :3, :3], flange[..., :3, 3]

    wrist_centre = pos - d6 * rot[..., :, 2]
    radius = jnp.hypot(wrist_centre[..., 0], wrist_centre[..., 1])
    shoulder_ratio = d4 / jnp.maximum(radius, 1e-9)
    q1 = (
        jnp.arctan2(wrist_centre[..., 1], wrist_centre[..., 0])
        + shoulder_sign * _safe_acos(shoulder_ratio)
        + jnp.pi / 2
    )
    s1, c1 = jnp.sin(q1), jnp.cos(q1)

    wrist_ratio = (pos[..., 0] * s1 - pos[..., 1] * c1 - d4) / d6
    q5 = wrist_sign * _safe_acos(wrist_ratio)
    s5 = jnp.sin(q5)
    s5_safe = jnp.where(jnp.abs(s5) < 1e-9, 1e-9, s5)
    q6 = jnp.arctan2(
        (-rot[..., 0, 1] * s1 + rot[..., 1, 1] * c1) / s5_safe,
        (rot[..., 0, 0] * s1 - rot[..., 1, 0] * c1) / s5_safe,
    )

    t01 = _dh_transform(q1, d1, 0.0, DH_ALPHA[0])
    t45 = _dh_transform(q5, d5, 0.0, DH_ALPHA[4])
    t56 = _dh_transform(q6, d6, 0.0, DH_ALPHA[5])
    t14 = jnp.linalg.inv(t01) @ flange @ jnp.linalg.inv(t45 @ t56)
    # Frame 4's origin in frame 1: the shoulder-lift/elbow pair is a planar two-link arm in
    # frame 1's x-y plane (the z component is the constant d4 offset).
    p14x, p14y = t14[..., 0, 3], t14[..., 1, 3]
    elbow_ratio = (p14x**2 + p14y**2 - a2**2 - a3**2) / (2 * a2 * a3)
    q3 = elbow_sign * _safe_acos(elbow_ratio)
    q2 = jnp.arctan2(p14y, p14x) - jnp.arctan2(a3 * jnp.sin(q3), a2 + a3 * jnp.cos(q3))
    t12 = _dh_transform(q2, 0.0, a2, DH_ALPHA[1])
    t23 = _dh_transform(q3, 0.0, a3, DH_ALPHA[2])
    t34 = jnp.linalg.inv(t12 @ t23) @ t14
    q4 = jnp.arctan2(t34[..., 1, 0], t34[..., 0, 0])

    q = jnp.stack([q1, q2, q3, q4, q5, q6], -1)
    # Wrapped to [-pi, pi), every angle lies inside the joint limits, so they need no check.
    q = (q + jnp.pi) % (2 * jnp.pi) - jnp.pi
    reachable = (
        (shoulder_ratio <= 1.0)
        & (jnp.abs(wrist_ratio) <= 1.0)
        & (jnp.abs(elbow_ratio) <= 1.0)
        & (jnp.abs(s5) > 1e-6)
    )
    return q, reachable


def tip_inverse_kinematics(
    tip, yaw=None, base_position=BASE_POSITION, tool_offset=TOOL_OFFSET, branch=BRANCH
):
    """Joint angles [..., 6] putting the tip at ``tip`` [..., 3] (table frame), pointing down.

    ``yaw`` is the tool heading (default :func:`tool_yaw_for`). Returns ``(q, reachable)``.
    """
    tip = jnp.asarray(tip, jnp.float32)
    if yaw is None:
        yaw = tool_yaw_for(tip[..., :2], base_position)
    rot = downward_tool_rotation(yaw)
    flange_pos = tip - jnp.asarray(base_position, jnp.float32) - tool_offset * rot[..., :, 2]
    flange = jnp.concatenate(
        [
            jnp.concatenate([rot, flange_pos[..., :, None]], -1),
            jnp.broadcast_to(jnp.asarray([[0.0, 0.0, 0.0, 1.0]]), rot.shape[:-2] + (1, 4)),
        ],
        -2,
    )
    return inverse_kinematics(flange, branch)
