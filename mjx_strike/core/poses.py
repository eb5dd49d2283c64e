"""Planar poses (x, y, yaw) of objects resting flat on the table, and their free-joint qpos."""

import jax.numpy as jnp


def yaw_of_quaternion(quat):
    """Yaw [...] of unit quaternions [..., 4] (w, x, y, z)."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quaternion_of_yaw(yaw):
    half = yaw / 2
    zero = jnp.zeros_like(half)
    return jnp.stack([jnp.cos(half), zero, zero, jnp.sin(half)], -1)


def free_joint_qpos(pose, height):
    """The 7 qpos of a free body resting flat on the table at ``pose`` (x, y, yaw)."""
    return jnp.concatenate([jnp.asarray(pose[:2]), jnp.reshape(height / 2, (1,)), quaternion_of_yaw(pose[2])])


def planar_poses(free_qpos):
    """Poses [..., 3] (x, y, yaw) of free bodies from their qpos [..., 7]."""
    return jnp.concatenate([free_qpos[..., :2], yaw_of_quaternion(free_qpos[..., 3:7])[..., None]], -1)
