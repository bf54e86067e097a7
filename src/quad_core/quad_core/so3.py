"""Rotation matrices as numpy arrays, for the laws written on SO(3) (quad_se3, quad_pid).

Conventions as :mod:`quad_core.rotation`: R body-to-world, ZYX Euler angles
R = Rz(psi) Ry(theta) Rx(phi). ROS-free.
"""
from __future__ import annotations

import math

import numpy as np

from quad_core.rotation import rotation_matrix


def hat(v) -> np.ndarray:
    """[v]x: hat(v) @ u == cross(v, u)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def vee(m) -> np.ndarray:
    """The inverse of :func:`hat`, of the skew part (m - m^T)/2 of ``m``."""
    return np.array([m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]]) / 2.0


def euler_zyx(R) -> tuple:
    """(phi, theta, psi) of R = Rz(psi) Ry(theta) Rx(phi)."""
    return (math.atan2(R[2][1], R[2][2]), -math.asin(max(-1.0, min(1.0, R[2][0]))),
            math.atan2(R[1][0], R[0][0]))


def matrix_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi) (quad_core.rotation.rotation_matrix, as an array)."""
    return np.array(rotation_matrix(phi, theta, psi))


def rotation_rate(R0: np.ndarray, R1: np.ndarray, dt: float) -> np.ndarray:
    """The constant body rate (frame of R0) that turns R0 into R1 in dt: log(R0^T R1) / dt,
    from vee(A) = sin(angle) n."""
    A = R0.T @ R1
    angle = math.acos(max(-1.0, min(1.0, (A[0, 0] + A[1, 1] + A[2, 2] - 1.0) / 2.0)))
    s = math.sin(angle)
    return (angle / s if s > 1e-9 else 1.0) / dt * vee(A)
