"""Newton-Euler rigid-body dynamics of the quadcopter (docs/model.md §2).

Eqs. 5, 8 and 11-17 of the study, corrected (docs/model.md §11).

State vector s (13 floats): position (3, m, world), velocity (3, m/s, world),
attitude quaternion (w, x, y, z, body-to-world), body rates (p, q, r, rad/s).

    m p_ddot = R [0 0 U1]^T - m g e_z - c_d v + F_ext                (eqs. 7, 12-14 corrected)
    I w_dot  = -w x (I w) - w x h + (U2, U3, U4),  h = -Jr Omega_d e_z   (eqs. 8, 15-17)
    q_dot    = 1/2 q (x) (0, w)

The plant integrates this full model (no small-angle simplification); the controllers use
the paper's near-hover model, so the plant is truer than the controllers' model.
The rotors' angular momentum h comes from the mixer's spin signs (quad_core.contract.SPIN,
GYRO_SIGN), so the gyroscopic term is +Jr Omega_d (w x e_z), the opposite of eq. (11) as
printed (a typo of the study: docs/model.md §3, §11).
"""
from __future__ import annotations

import math

from quad_core.contract import GYRO_SIGN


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
    ixx, iyy, izz = p.ixx, p.iyy, p.izz
    gj = GYRO_SIGN * p.rotor_inertia   # I w_dot gets gj Omega_d (w x e_z) = gj Omega_d (q, -p, 0)
    dp = (wq * wr * (iyy - izz) + gj * wq * om_d + tau[0]) / ixx
    dq = (wp * wr * (izz - ixx) - gj * wp * om_d + tau[1]) / iyy
    dr = (wp * wq * (ixx - iyy) + tau[2]) / izz
    return (vx, vy, vz, ax, ay, az, dqw, dqx, dqy, dqz, dp, dq, dr)


def rk4_step(s, h, u1, tau, om_d, p, f_ext=(0.0, 0.0, 0.0)):
    """One classical Runge-Kutta step of length h (s) with the inputs held; renormalises q."""
    return rk4_steps(s, h, 1, u1, tau, om_d, p, f_ext)


def rk4_steps(s, h, n, u1, tau, om_d, p, f_ext=(0.0, 0.0, 0.0)):
    """``n`` steps of :func:`rk4_step` with the inputs held: the same floats, bit for bit.

    The plant holds its inputs over a control period and integrates it in n sub-steps,
    so this is the hot loop of the simulation. It is :func:`derivative` inlined four times
    with every constant hoisted out of the loop and each expression kept in the order
    :func:`derivative` evaluates it, so the rounding is the same (tested). Only factors of
    2 move, which scale a float exactly: r13 a = (..) (2a), the quaternion rates lose their
    1/2 to the step (h/4, h/12), and the q_w rate its sign to a subtraction. The
    positions' intermediate stages are dropped (nothing reads them).
    """
    m = p.mass
    a = u1 / m
    a2 = 2.0 * a
    c = p.linear_drag / m
    g = p.gravity
    fx, fy, fz = f_ext[0] / m, f_ext[1] / m, f_ext[2] / m
    ixx, iyy, izz = p.ixx, p.iyy, p.izz
    gj = GYRO_SIGN * p.rotor_inertia
    kp, kq, kr = iyy - izz, izz - ixx, ixx - iyy
    t0, t1, t2 = tau
    hh = 0.5 * h
    h6 = h / 6.0
    hq, hq1, hq6 = 0.5 * hh, 0.5 * h, 0.5 * h6      # steps of the quaternion's 2 q_dot
    x, y, z, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr = s
    for _ in range(n):
        # k1 at s. (Pw, Sx, Sy, Sz) = 2 q_dot with the sign of Pw flipped: q_dot_w = -Pw/2.
        r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
        a1x = (qx * qz + qw * qy) * a2 - c * vx + fx
        a1y = (qy * qz - qw * qx) * a2 - c * vy + fy
        a1z = r33 * a - g - c * vz + fz
        p1w = qx * wp + qy * wq + qz * wr
        s1x = qw * wp + qy * wr - qz * wq
        s1y = qw * wq + qz * wp - qx * wr
        s1z = qw * wr + qx * wq - qy * wp
        e1p = (wq * wr * kp + gj * wq * om_d + t0) / ixx
        e1q = (wp * wr * kq - gj * wp * om_d + t1) / iyy
        e1r = (wp * wq * kr + t2) / izz
        # k2 at s + h/2 k1
        v2x, v2y, v2z = vx + hh * a1x, vy + hh * a1y, vz + hh * a1z
        bw, bx, by, bz = qw - hq * p1w, qx + hq * s1x, qy + hq * s1y, qz + hq * s1z
        bp, bq, br = wp + hh * e1p, wq + hh * e1q, wr + hh * e1r
        r33 = 1.0 - 2.0 * (bx * bx + by * by)
        a2x = (bx * bz + bw * by) * a2 - c * v2x + fx
        a2y = (by * bz - bw * bx) * a2 - c * v2y + fy
        a2z = r33 * a - g - c * v2z + fz
        p2w = bx * bp + by * bq + bz * br
        s2x = bw * bp + by * br - bz * bq
        s2y = bw * bq + bz * bp - bx * br
        s2z = bw * br + bx * bq - by * bp
        e2p = (bq * br * kp + gj * bq * om_d + t0) / ixx
        e2q = (bp * br * kq - gj * bp * om_d + t1) / iyy
        e2r = (bp * bq * kr + t2) / izz
        # k3 at s + h/2 k2
        v3x, v3y, v3z = vx + hh * a2x, vy + hh * a2y, vz + hh * a2z
        bw, bx, by, bz = qw - hq * p2w, qx + hq * s2x, qy + hq * s2y, qz + hq * s2z
        bp, bq, br = wp + hh * e2p, wq + hh * e2q, wr + hh * e2r
        r33 = 1.0 - 2.0 * (bx * bx + by * by)
        a3x = (bx * bz + bw * by) * a2 - c * v3x + fx
        a3y = (by * bz - bw * bx) * a2 - c * v3y + fy
        a3z = r33 * a - g - c * v3z + fz
        p3w = bx * bp + by * bq + bz * br
        s3x = bw * bp + by * br - bz * bq
        s3y = bw * bq + bz * bp - bx * br
        s3z = bw * br + bx * bq - by * bp
        e3p = (bq * br * kp + gj * bq * om_d + t0) / ixx
        e3q = (bp * br * kq - gj * bp * om_d + t1) / iyy
        e3r = (bp * bq * kr + t2) / izz
        # k4 at s + h k3
        v4x, v4y, v4z = vx + h * a3x, vy + h * a3y, vz + h * a3z
        bw, bx, by, bz = qw - hq1 * p3w, qx + hq1 * s3x, qy + hq1 * s3y, qz + hq1 * s3z
        bp, bq, br = wp + h * e3p, wq + h * e3q, wr + h * e3r
        r33 = 1.0 - 2.0 * (bx * bx + by * by)
        a4x = (bx * bz + bw * by) * a2 - c * v4x + fx
        a4y = (by * bz - bw * bx) * a2 - c * v4y + fy
        a4z = r33 * a - g - c * v4z + fz
        p4w = bx * bp + by * bq + bz * br
        s4x = bw * bp + by * br - bz * bq
        s4y = bw * bq + bz * bp - bx * br
        s4z = bw * br + bx * bq - by * bp
        e4p = (bq * br * kp + gj * bq * om_d + t0) / ixx
        e4q = (bp * br * kq - gj * bp * om_d + t1) / iyy
        e4r = (bp * bq * kr + t2) / izz
        # combine
        x = x + h6 * (vx + 2.0 * v2x + 2.0 * v3x + v4x)
        y = y + h6 * (vy + 2.0 * v2y + 2.0 * v3y + v4y)
        z = z + h6 * (vz + 2.0 * v2z + 2.0 * v3z + v4z)
        vx = vx + h6 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x)
        vy = vy + h6 * (a1y + 2.0 * a2y + 2.0 * a3y + a4y)
        vz = vz + h6 * (a1z + 2.0 * a2z + 2.0 * a3z + a4z)
        qw = qw - hq6 * (p1w + 2.0 * p2w + 2.0 * p3w + p4w)
        qx = qx + hq6 * (s1x + 2.0 * s2x + 2.0 * s3x + s4x)
        qy = qy + hq6 * (s1y + 2.0 * s2y + 2.0 * s3y + s4y)
        qz = qz + hq6 * (s1z + 2.0 * s2z + 2.0 * s3z + s4z)
        wp = wp + h6 * (e1p + 2.0 * e2p + 2.0 * e3p + e4p)
        wq = wq + h6 * (e1q + 2.0 * e2q + 2.0 * e3q + e4q)
        wr = wr + h6 * (e1r + 2.0 * e2r + 2.0 * e3r + e4r)
        nq = math.sqrt(qw ** 2 + qx ** 2 + qy ** 2 + qz ** 2)
        qw /= nq
        qx /= nq
        qy /= nq
        qz /= nq
    return [x, y, z, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr]


def energy(s, p):
    """Mechanical energy (J): translational + rotational kinetic + potential (z up)."""
    v2 = s[3] ** 2 + s[4] ** 2 + s[5] ** 2
    rot = p.ixx * s[10] ** 2 + p.iyy * s[11] ** 2 + p.izz * s[12] ** 2
    return 0.5 * p.mass * v2 + 0.5 * rot + p.mass * p.gravity * s[2]
