"""Newton-Euler rigid-body dynamics of the quadcopter (MODEL.md; eqs. 5, 8, 11-17 corrected).

State vector s (13 floats): position (3, m, world), velocity (3, m/s, world),
attitude quaternion (w, x, y, z, body-to-world), body rates (p, q, r, rad/s).

    m p_ddot = R [0 0 U1]^T - m g e_z - c_d v + F_ext                (eqs. 7, 12-14 corrected)
    I w_dot  = -w x (I w) - Jr Omega_d (w x e_z) + (U2, U3, U4)       (eqs. 8, 11, 15-17)
    q_dot    = 1/2 q (x) (0, w)

The plant integrates this full model (no small-angle simplification); the controllers use
the paper's near-hover model, so the plant is truer than the controllers' model.
"""
from __future__ import annotations

import math


def derivative(s, u1, tau, om_d, p, f_ext=(0.0, 0.0, 0.0)):
    """Time derivative of the 13-state ``s``.

    u1: total thrust N (body z); tau: (U2, U3, U4) N m; om_d: Omega_d rad/s;
    p: VehicleParams; f_ext: external force N, world (wind).
    """
    _, _, _, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr = s
    m = p.mass
    # Third column of R(q): the body z axis in the world.
    r13 = 2.0 * (qx * qz + qw * qy)
    r23 = 2.0 * (qy * qz - qw * qx)
    r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
    a = u1 / m
    c = p.linear_drag / m
    ax = r13 * a - c * vx + f_ext[0] / m
    ay = r23 * a - c * vy + f_ext[1] / m
    az = r33 * a - p.gravity - c * vz + f_ext[2] / m
    dqw = 0.5 * (-qx * wp - qy * wq - qz * wr)
    dqx = 0.5 * (qw * wp + qy * wr - qz * wq)
    dqy = 0.5 * (qw * wq + qz * wp - qx * wr)
    dqz = 0.5 * (qw * wr + qx * wq - qy * wp)
    ixx, iyy, izz, jr = p.ixx, p.iyy, p.izz, p.rotor_inertia
    dp = (wq * wr * (iyy - izz) - jr * wq * om_d + tau[0]) / ixx
    dq = (wp * wr * (izz - ixx) + jr * wp * om_d + tau[1]) / iyy
    dr = (wp * wq * (ixx - iyy) + tau[2]) / izz
    return (vx, vy, vz, ax, ay, az, dqw, dqx, dqy, dqz, dp, dq, dr)


def rk4_step(s, h, u1, tau, om_d, p, f_ext=(0.0, 0.0, 0.0)):
    """One classical Runge-Kutta step of length h (s) with the inputs held; renormalises q."""
    k1 = derivative(s, u1, tau, om_d, p, f_ext)
    s2 = [si + 0.5 * h * ki for si, ki in zip(s, k1)]
    k2 = derivative(s2, u1, tau, om_d, p, f_ext)
    s3 = [si + 0.5 * h * ki for si, ki in zip(s, k2)]
    k3 = derivative(s3, u1, tau, om_d, p, f_ext)
    s4 = [si + h * ki for si, ki in zip(s, k3)]
    k4 = derivative(s4, u1, tau, om_d, p, f_ext)
    h6 = h / 6.0
    out = [si + h6 * (a + 2.0 * b + 2.0 * c + d)
           for si, a, b, c, d in zip(s, k1, k2, k3, k4)]
    n = math.sqrt(out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2)
    out[6] /= n
    out[7] /= n
    out[8] /= n
    out[9] /= n
    return out


def energy(s, p):
    """Mechanical energy (J): translational + rotational kinetic + potential (z up)."""
    v2 = s[3] ** 2 + s[4] ** 2 + s[5] ** 2
    rot = p.ixx * s[10] ** 2 + p.iyy * s[11] ** 2 + p.izz * s[12] ** 2
    return 0.5 * p.mass * v2 + 0.5 * rot + p.mass * p.gravity * s[2]
