"""Small independent numpy reference implementations (rotations, quaternions) that the
unit tests check the product's math against."""
from __future__ import annotations

import math

import numpy as np


def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    """Independent R = Rz(psi) Ry(theta) Rx(phi), body-to-world."""
    return rz(psi) @ ry(theta) @ rx(phi)


def euler_from_matrix(R: np.ndarray) -> tuple:
    """Independent ZYX Euler extraction (valid away from theta = +-pi/2)."""
    phi = math.atan2(R[2, 1], R[2, 2])
    theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    psi = math.atan2(R[1, 0], R[0, 0])
    return phi, theta, psi


def skew(w) -> np.ndarray:
    """[w]x such that skew(w) @ v == cross(w, v)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def quat_matrix_np(q) -> np.ndarray:
    """Independent rotation matrix of a unit quaternion (w, x, y, z) via the Rodrigues form."""
    w, v = q[0], np.asarray(q[1:], dtype=float)
    return (w * w - v @ v) * np.eye(3) + 2.0 * np.outer(v, v) + 2.0 * w * skew(v)


def random_unit_quat(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def hamilton(a, b) -> np.ndarray:
    """Quaternion product a (x) b, both (w, x, y, z)."""
    aw, av = a[0], np.asarray(a[1:], dtype=float)
    bw, bv = b[0], np.asarray(b[1:], dtype=float)
    return np.concatenate(([aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)))
