"""Analytic planar kinematics of serial chains: link end points and the fingertip Jacobian.

Joint ``i`` turns link ``i`` relative to link ``i - 1``, so link ``i`` points along the cumulative
angle ``phi_i = q_1 + ... + q_i`` and its end point is
``p_i = sum_{j <= i} l_j (cos phi_j, sin phi_j)``, relative to the base joint.

:func:`link_points` is the scalar version the envs use every step (plain Python is faster than
NumPy for one arm of at most 16 links); :func:`batched_link_points` is the vectorised version for
many arms at once (padded links of length 0 repeat the last real end point).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def link_points(lengths: Sequence[float], angles: Sequence[float]) -> list[float]:
    """End points of the links of one arm, flattened.

    Args:
        lengths: link lengths in metres, base to tip.
        angles: joint angles in radians, base to tip (same length).

    Returns:
        ``[p1x, p1y, p2x, p2y, ..., pNx, pNy]`` in metres, relative to the base joint.
    """
    out: list[float] = []
    phi = x = y = 0.0
    for length, q in zip(lengths, angles, strict=True):
        phi += q
        x += length * math.cos(phi)
        y += length * math.sin(phi)
        out.append(x)
        out.append(y)
    return out


def batched_link_points(lengths: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """End points of the links of K arms.

    Args:
        lengths: ``[K, N]`` link lengths in metres (0 for padded links).
        angles: ``[K, N]`` joint angles in radians.

    Returns:
        ``[K, N, 2]`` end points in metres, relative to each arm's base joint.
    """
    phi = np.cumsum(angles, axis=-1)  # [K, N]
    steps = np.stack((lengths * np.cos(phi), lengths * np.sin(phi)), axis=-1)  # [K, N, 2]
    return np.cumsum(steps, axis=-2)  # [K, N, 2]


def fingertip_jacobian(points: np.ndarray) -> np.ndarray:
    """Jacobian of the fingertip position with respect to the joint angles, from the end points.

    Column ``j`` is ``z x (tip - joint_j)``: turning joint ``j`` swings everything beyond it about
    that joint (joint 1 sits at the origin, joint ``j > 1`` at ``p_{j-1}``).

    Args:
        points: ``[N, 2]`` link end points of one arm, relative to the base joint.

    Returns:
        ``[2, N]`` Jacobian in metres per radian.
    """
    joints = np.vstack((np.zeros((1, 2)), points[:-1]))  # [N, 2] joint positions
    lever = points[-1] - joints  # [N, 2] tip relative to each joint
    return np.stack((-lever[:, 1], lever[:, 0]))  # [2, N]
