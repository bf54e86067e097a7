"""Attitude helpers shared by the plant and the controllers.

Conventions (docs/model.md §1): world frame ENU (z up), body frame FLU, ZYX Euler angles
R = Rz(psi) Ry(theta) Rx(phi). Quaternions inside this module are (w, x, y, z);
geometry_msgs puts w last, and :mod:`quad_core.messages` does that reordering.

Everything here is plain ``math`` on floats: these run many times per control step and
a numpy call on a 3-vector costs more than the arithmetic.
"""
from __future__ import annotations

import math


def wrap_angle(a: float) -> float:
    """Wrap an angle (rad) to (-pi, pi]."""
    w = math.fmod(a + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


def rotation_matrix(phi: float, theta: float, psi: float) -> tuple:
    """Body-to-world rotation R = Rz(psi) Ry(theta) Rx(phi), row-major 3x3 tuple.

    This is eq. (1) of the paper with its entries (1,2), (1,3) and (2,3) corrected
    (docs/model.md §11).
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return (
        (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
        (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
        (-st, ct * sf, ct * cf),
    )


def euler_to_quat(phi: float, theta: float, psi: float) -> tuple:
    """ZYX Euler angles (rad) to a unit quaternion (w, x, y, z)."""
    cf, sf = math.cos(phi / 2), math.sin(phi / 2)
    ct, st = math.cos(theta / 2), math.sin(theta / 2)
    cp, sp = math.cos(psi / 2), math.sin(psi / 2)
    return (
        cf * ct * cp + sf * st * sp,
        sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp,
        cf * ct * sp - sf * st * cp,
    )


def quat_to_euler(w: float, x: float, y: float, z: float) -> tuple:
    """Unit quaternion (w, x, y, z) to ZYX Euler angles (phi, theta, psi), rad.

    theta is clamped to [-pi/2, pi/2] (asin of a value rounded past 1 would be NaN).
    """
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    theta = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, theta, psi


def quat_to_matrix(w: float, x: float, y: float, z: float) -> tuple:
    """Unit quaternion (w, x, y, z) to the body-to-world rotation matrix (row-major)."""
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def body_rates_to_euler_rates(phi: float, theta: float, p: float, q: float, r: float) -> tuple:
    """(phi_dot, theta_dot, psi_dot) = T(phi, theta) (p, q, r), eq. (3). rad/s.

    Singular at theta = +-pi/2; the controllers limit tilt far below that.
    """
    sf, cf = math.sin(phi), math.cos(phi)
    ct = math.cos(theta)
    tt = math.tan(theta)
    return (
        p + sf * tt * q + cf * tt * r,
        cf * q - sf * r,
        (sf * q + cf * r) / ct,
    )


def euler_rates_to_body_rates(phi: float, theta: float, dphi: float, dtheta: float,
                              dpsi: float) -> tuple:
    """Inverse of :func:`body_rates_to_euler_rates`: (p, q, r) = T^-1 (phi_dot, ...), eq. (2)."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    return (
        dphi - st * dpsi,
        cf * dtheta + sf * ct * dpsi,
        -sf * dtheta + cf * ct * dpsi,
    )
