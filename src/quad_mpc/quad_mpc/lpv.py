"""LPV model of the rotational dynamics (eqs. 15-17, 34) and its discretisation (eq. 35).

State x = (phi, phi_dot, theta, theta_dot, psi, psi_dot), input u = (U2, U3, U4).
Under Assumption 1 (near hover: p = phi_dot, q = theta_dot, r = psi_dot), eqs. (15)-(17):

    phi_ddot   = a1 theta_dot psi_dot - (Jr/Ixx) theta_dot Omega_d + U2/Ixx
    theta_ddot = a2 phi_dot psi_dot   + (Jr/Iyy) phi_dot Omega_d   + U3/Iyy
    psi_ddot   = a3 phi_dot theta_dot                              + U4/Izz

with a1 = (Iyy - Izz)/Ixx, a2 = (Izz - Ixx)/Iyy, a3 = (Ixx - Iyy)/Izz.
The printed matrix (34) is garbled (wrong rows, a2 written as a1). This module writes each
product of two rates as (frozen rate) x (state), with the scheduling variables
rho = (phi_dot_s, theta_dot_s, psi_dot_s, Omega_d):

    A[1,3] = a1 psi_dot_s - (Jr/Ixx) Omega_d      (phi_ddot   <- theta_dot)
    A[3,1] = a2 psi_dot_s + (Jr/Iyy) Omega_d      (theta_ddot <- phi_dot)
    A[5,1] = a3 theta_dot_s / 2                   (psi_ddot   <- phi_dot)
    A[5,3] = a3 phi_dot_s / 2                     (psi_ddot   <- theta_dot)

so A(rho) x equals the nonlinear right-hand side exactly when x's rates equal rho's
(tested). The psi_ddot product is split half/half between its two factors, as (34) does.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm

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
    A[1, 3] = a1 * dpsi - jr / ixx * om_d
    A[3, 1] = a2 * dpsi + jr / iyy * om_d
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
    return np.array([
        dphi,
        (iyy - izz) / ixx * dtheta * dpsi - jr / ixx * dtheta * om_d + u[0] / ixx,
        dtheta,
        (izz - ixx) / iyy * dphi * dpsi + jr / iyy * dphi * om_d + u[1] / iyy,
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
