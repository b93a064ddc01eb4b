"""Tests of morph.envs.kinematics: scalar and batched forward kinematics, and the Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

from morph.envs.kinematics import batched_link_points, fingertip_jacobian, link_points


def test_scalar_and_batched_agree_and_links_keep_their_lengths() -> None:
    rng = np.random.default_rng(0)
    lengths = rng.uniform(0.05, 0.5, size=(5, 7))  # [K, N]
    angles = rng.uniform(-np.pi, np.pi, size=(5, 7))  # [K, N]
    batched = batched_link_points(lengths, angles)  # [K, N, 2]
    for k in range(5):
        scalar = np.array(link_points(lengths[k].tolist(), angles[k].tolist())).reshape(7, 2)
        np.testing.assert_allclose(scalar, batched[k], atol=1e-12)
        joints = np.vstack((np.zeros((1, 2)), scalar))
        np.testing.assert_allclose(np.linalg.norm(np.diff(joints, axis=0), axis=1), lengths[k])


def test_known_configuration() -> None:
    pts = link_points([1.0, 2.0], [np.pi / 2, -np.pi / 2])
    np.testing.assert_allclose(pts, [0.0, 1.0, 2.0, 1.0], atol=1e-12)


def test_padded_links_of_length_zero_repeat_the_tip() -> None:
    lengths = np.array([[0.3, 0.2, 0.0, 0.0]])
    angles = np.array([[0.4, -1.0, 2.0, 3.0]])
    pts = batched_link_points(lengths, angles)[0]
    np.testing.assert_allclose(pts[2], pts[1])
    np.testing.assert_allclose(pts[3], pts[1])


def test_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(1)
    lengths = rng.uniform(0.1, 0.4, size=5).tolist()
    q = rng.uniform(-np.pi, np.pi, size=5)
    points = np.array(link_points(lengths, q.tolist())).reshape(5, 2)
    jac = fingertip_jacobian(points)
    eps = 1e-6
    for j in range(5):
        dq = np.zeros(5)
        dq[j] = eps
        hi = np.array(link_points(lengths, (q + dq).tolist())[-2:])
        lo = np.array(link_points(lengths, (q - dq).tolist())[-2:])
        np.testing.assert_allclose(jac[:, j], (hi - lo) / (2 * eps), atol=1e-8)


def test_length_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError):
        link_points([1.0, 1.0], [0.0])
