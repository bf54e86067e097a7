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
    so this is the hot loop of the simulation. It is :func:`derivative` inlined, with every
    constant hoisted out of the loop and each expression kept in the order
    :func:`derivative` evaluates it, so the rounding is the same (tested). The four
    stages differ only in their state (s, then s plus h/2, h/2, h times the previous
    stage) and weight (1, 2, 2, 1): one inlined loop over them adds each weighted stage
    to sums started at k1, in the order of k1 + 2 k2 + 2 k3 + k4 (a weight of 1 or 2
    scales a float exactly). Only factors of 2 move otherwise: r13 a = (..) (2a), the
    quaternion rates lose their 1/2 to the step (h/4, h/12), and the q_w rate its sign to
    a subtraction. The positions' intermediate stages are dropped (nothing reads them).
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
    hq6 = 0.5 * h6
    weights = (1.0, 2.0, 2.0, 1.0)
    # (step of v and w, step of the quaternion's 2 q_dot) from s to the states of k2..k4
    steps = ((hh, 0.5 * hh), (hh, 0.5 * hh), (h, 0.5 * h))
    x, y, z, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr = s
    for _ in range(n):
        bvx, bvy, bvz, bw, bx, by, bz, bp, bq, br = vx, vy, vz, qw, qx, qy, qz, wp, wq, wr
        for i in range(4):
            # k_i at the stage's state b (k1: at s). (pw, sx, sy, sz) = 2 q_dot with the
            # sign of pw flipped: q_dot_w = -pw/2.
            r33 = 1.0 - 2.0 * (bx * bx + by * by)
            ax = (bx * bz + bw * by) * a2 - c * bvx + fx
            ay = (by * bz - bw * bx) * a2 - c * bvy + fy
            az = r33 * a - g - c * bvz + fz
            pw = bx * bp + by * bq + bz * br
            sx = bw * bp + by * br - bz * bq
            sy = bw * bq + bz * bp - bx * br
            sz = bw * br + bx * bq - by * bp
            ep = (bq * br * kp + gj * bq * om_d + t0) / ixx
            eq = (bp * br * kq - gj * bp * om_d + t1) / iyy
            er = (bp * bq * kr + t2) / izz
            if i == 0:                  # the weighted sums start at k1 itself
                Vx, Vy, Vz, Ax, Ay, Az = bvx, bvy, bvz, ax, ay, az
                Pw, Sx, Sy, Sz, Ep, Eq, Er = pw, sx, sy, sz, ep, eq, er
            else:
                wt = weights[i]
                Vx, Vy, Vz = Vx + wt * bvx, Vy + wt * bvy, Vz + wt * bvz
                Ax, Ay, Az = Ax + wt * ax, Ay + wt * ay, Az + wt * az
                Pw, Sx, Sy, Sz = Pw + wt * pw, Sx + wt * sx, Sy + wt * sy, Sz + wt * sz
                Ep, Eq, Er = Ep + wt * ep, Eq + wt * eq, Er + wt * er
            if i < 3:                   # the next stage's state: s + its step x k_i
                hs, hqs = steps[i]
                bvx, bvy, bvz = vx + hs * ax, vy + hs * ay, vz + hs * az
                bw, bx, by, bz = qw - hqs * pw, qx + hqs * sx, qy + hqs * sy, qz + hqs * sz
                bp, bq, br = wp + hs * ep, wq + hs * eq, wr + hs * er
        x, y, z = x + h6 * Vx, y + h6 * Vy, z + h6 * Vz
        vx, vy, vz = vx + h6 * Ax, vy + h6 * Ay, vz + h6 * Az
        qw, qx, qy, qz = qw - hq6 * Pw, qx + hq6 * Sx, qy + hq6 * Sy, qz + hq6 * Sz
        wp, wq, wr = wp + h6 * Ep, wq + h6 * Eq, wr + h6 * Er
        nq = math.sqrt(qw ** 2 + qx ** 2 + qy ** 2 + qz ** 2)
        qw, qx, qy, qz = qw / nq, qx / nq, qy / nq, qz / nq
    return [x, y, z, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr]


def energy(s, p):
    """Mechanical energy (J): translational + rotational kinetic + potential (z up)."""
    v2 = s[3] ** 2 + s[4] ** 2 + s[5] ** 2
    rot = p.ixx * s[10] ** 2 + p.iyy * s[11] ** 2 + p.izz * s[12] ** 2
    return 0.5 * p.mass * v2 + 0.5 * rot + p.mass * p.gravity * s[2]
