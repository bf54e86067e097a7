"""LPV model of the rotational dynamics (eqs. 15-17, 34) and its discretisation (eq. 35).

State x = (phi, phi_dot, theta, theta_dot, psi, psi_dot), input u = (U2, U3, U4).
Under Assumption 1 (near hover: p = phi_dot, q = theta_dot, r = psi_dot), eqs. (15)-(17):

    phi_ddot   = a1 theta_dot psi_dot + (Jr/Ixx) theta_dot Omega_d + U2/Ixx
    theta_ddot = a2 phi_dot psi_dot   - (Jr/Iyy) phi_dot Omega_d   + U3/Iyy
    psi_ddot   = a3 phi_dot theta_dot                              + U4/Izz

with a1 = (Iyy - Izz)/Ixx, a2 = (Izz - Ixx)/Iyy, a3 = (Ixx - Iyy)/Izz. The Jr terms are
GYRO_SIGN Jr Omega_d (w x e_z) with the sign from the mixer's spins (quad_core.contract),
the plant's term (docs/model.md §2, §3); eq. (11) prints the opposite sign.
The printed matrix (34) is garbled (wrong rows, a2 written as a1). This module writes each
product of two rates as (frozen rate) x (state), with the scheduling variables
rho = (phi_dot_s, theta_dot_s, psi_dot_s, Omega_d):

    A[1,3] = a1 psi_dot_s + (Jr/Ixx) Omega_d      (phi_ddot   <- theta_dot)
    A[3,1] = a2 psi_dot_s - (Jr/Iyy) Omega_d      (theta_ddot <- phi_dot)
    A[5,1] = a3 theta_dot_s / 2                   (psi_ddot   <- phi_dot)
    A[5,3] = a3 phi_dot_s / 2                     (psi_ddot   <- theta_dot)

so A(rho) x equals the nonlinear right-hand side exactly when x's rates equal rho's
(tested). The psi_ddot product is split half/half between its two factors, as (34) does.
The model and what (34) prints: docs/model.md §6; the discretisations: §7.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from quad_core.contract import GYRO_SIGN

NX, NU = 6, 3
# Entries the scheduling variables can make nonzero (row, col): kept structural for OSQP.
SCHEDULED = ((1, 3), (3, 1), (5, 1), (5, 3))


def continuous(ixx: float, iyy: float, izz: float, jr: float, rho) -> tuple:
    """(A, B) of x_dot = A(rho) x + B u."""
    dphi, dtheta, dpsi, om_d = rho
    a1 = (iyy - izz) / ixx
    a2 = (izz - ixx) / iyy
    a3 = (ixx - iyy) / izz
    A = np.zeros((NX, NX))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    gj = GYRO_SIGN * jr
    A[1, 3] = a1 * dpsi + gj / ixx * om_d
    A[3, 1] = a2 * dpsi - gj / iyy * om_d
    A[5, 1] = a3 * dtheta / 2.0
    A[5, 3] = a3 * dphi / 2.0
    B = np.zeros((NX, NU))
    B[1, 0] = 1.0 / ixx
    B[3, 1] = 1.0 / iyy
    B[5, 2] = 1.0 / izz
    return A, B


def nonlinear_rhs(ixx, iyy, izz, jr, x, u, om_d) -> np.ndarray:
    """x_dot of eqs. (15)-(17) under Assumption 1, for checking the factorisation."""
    _, dphi, _, dtheta, _, dpsi = x
    gj = GYRO_SIGN * jr
    return np.array([
        dphi,
        (iyy - izz) / ixx * dtheta * dpsi + gj / ixx * dtheta * om_d + u[0] / ixx,
        dtheta,
        (izz - ixx) / iyy * dphi * dpsi - gj / iyy * dphi * om_d + u[1] / iyy,
        dpsi,
        (ixx - iyy) / izz * dphi * dtheta + u[2] / izz,
    ])


def discretize(A: np.ndarray, B: np.ndarray, ts: float, method: str) -> tuple:
    """(A_d, B_d) for sample time ts (s).

    ``euler``: A_d = I + A ts, B_d = B ts (the paper, eq. 35).
    ``zoh``:   exact zero-order hold, exp([[A, B], [0, 0]] ts).
    """
    if method == "euler":
        return np.eye(A.shape[0]) + A * ts, B * ts
    if method == "zoh":
        n, m = B.shape
        M = np.zeros((n + m, n + m))
        M[:n, :n] = A
        M[:n, n:] = B
        E = expm(M * ts)
        return E[:n, :n], E[:n, n:]
    raise ValueError(f"discretization must be 'euler' or 'zoh', got {method!r}")


# Beyond this |mu| = |A[1,3] A[3,1]| ts^2, zoh_structured hands over to the generic expm
# (its power series would start to lose digits to cancellation).
MU_MAX = 1.0
_INV_FACT = tuple(1.0 / math.factorial(j) for j in range(30))


def zoh_structured(ixx: float, iyy: float, izz: float, jr: float, rho, ts: float):
    """Exact zero-order hold of :func:`continuous` from its structure, without expm.

    The angles integrate the rates, and the rates obey r_dot = F r + G u with
    F = [[0, al, 0], [be, 0, 0], [ga, de, 0]] (al = A[1,3], be = A[3,1], ga = A[5,1],
    de = A[5,3]) and G = diag(1/Ixx, 1/Iyy, 1/Izz). K = [[0, al], [be, 0]] squares to
    lam I (lam = al be), so every power series in F is one in lam t^2: with
    c_k(t) = sum_n lam^n t^(2n+k) / (2n+k)!,  Phi_m = c_m I + c_(m+1) K is the m-fold
    integral of exp(K s) from 0 to t, and, g = (ga, de),

        exp(F t)          = [[Phi_0, 0], [g Phi_1, 1]]
        int_0^t exp(F s)  = [[Phi_1, 0], [g Phi_2, t]]         (Psi_1)
        int_0^t Psi_1     = [[Phi_2, 0], [g Phi_3, t^2/2]]     (Psi_2)

    so A_d = [[I, Psi_1], [0, exp(F t)]] and B_d = [[Psi_2 G], [Psi_1 G]] (angles, rates).
    Returns (A_d, B_d) like ``discretize(*continuous(...), ts, "zoh")`` (tested to 64 eps
    of each block's size), or None when |lam| ts^2 > MU_MAX: use that instead then.
    """
    dphi, dtheta, dpsi, om_d = rho
    gj = GYRO_SIGN * jr
    al = (iyy - izz) / ixx * dpsi + gj / ixx * om_d
    be = (izz - ixx) / iyy * dpsi - gj / iyy * om_d
    ga = (ixx - iyy) / izz * dtheta / 2.0
    de = (ixx - iyy) / izz * dphi / 2.0
    mu = al * be * ts * ts
    if not abs(mu) <= MU_MAX:
        return None
    # S_k(mu) = sum_n mu^n / (2n+k)!, k = 0..4, by Horner with as many terms as double
    # precision needs (|mu| <= 1: at most 10; at ts = 0.01 s typically 3).
    m = abs(mu)
    n_terms = 1
    while n_terms < 11 and m ** n_terms * _INV_FACT[2 * n_terms] > 1e-19:
        n_terms += 1
    c = []
    t = ts
    tk = 1.0
    for k in range(5):
        acc = _INV_FACT[k + 2 * (n_terms - 1)]
        for j in range(n_terms - 2, -1, -1):
            acc = _INV_FACT[k + 2 * j] + mu * acc
        c.append(acc * tk)                       # c_k = t^k S_k(mu)
        tk *= t
    c0, c1, c2, c3, c4 = c
    # Phi_m = [[c_m, c_(m+1) al], [c_(m+1) be, c_m]];  g Phi_m = (ga c_m + de be c_(m+1),
    # ga al c_(m+1) + de c_m).
    bx, by, bz = 1.0 / ixx, 1.0 / iyy, 1.0 / izz
    g1, h1 = ga * c1 + de * be * c2, ga * al * c2 + de * c1
    g2, h2 = ga * c2 + de * be * c3, ga * al * c3 + de * c2
    g3, h3 = ga * c3 + de * be * c4, ga * al * c4 + de * c3
    # State order (phi, phi_dot, theta, theta_dot, psi, psi_dot).
    Ad = np.array((
        1.0, c1, 0.0, c2 * al, 0.0, 0.0,
        0.0, c0, 0.0, c1 * al, 0.0, 0.0,
        0.0, c2 * be, 1.0, c1, 0.0, 0.0,
        0.0, c1 * be, 0.0, c0, 0.0, 0.0,
        0.0, g2, 0.0, h2, 1.0, t,
        0.0, g1, 0.0, h1, 0.0, 1.0)).reshape(6, 6)
    Bd = np.array((
        c2 * bx, c3 * al * by, 0.0,
        c1 * bx, c2 * al * by, 0.0,
        c3 * be * bx, c2 * by, 0.0,
        c2 * be * bx, c1 * by, 0.0,
        g3 * bx, h3 * by, t * t / 2.0 * bz,
        g2 * bx, h2 * by, t * bz)).reshape(6, 3)
    return Ad, Bd
