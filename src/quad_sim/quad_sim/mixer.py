"""Rotor mixing, eqs. (6) and (10): rotor speeds <-> (U1, U2, U3, U4).

Rotor i sits at angle alpha_i around the body z axis, at distance l, and spins with sign
sigma_i (+1: its reaction torque is +z). In the plus frame of eq. (10), M1 is at +x, M2 at
-y, M3 at -x, M4 at +y, and sigma = (-1, +1, -1, +1), so

    U1 = b sum(W_i),  U2 = l b (W4 - W2),  U3 = l b (W3 - W1),  U4 = d (W2 + W4 - W1 - W3)

with W_i = Omega_i^2. (The text's "U1 = l b sum" is a typo; its spin directions contradict
the sign of U4 in a z-up frame, so eq. (10) is taken as the definition; SPIN lives in
quad_core.contract, which also derives the rotors' angular momentum from it.) The X frame turns
every rotor by +45 degrees. Roll torque is sum(y_i F_i), pitch torque -sum(x_i F_i).
Frames, spins and the saturation priority: docs/model.md §3.
"""
from __future__ import annotations

import math

import numpy as np

from quad_core.contract import SPIN   # sigma_i for M1..M4: one definition, with h's sign
PLUS_ANGLES = (0.0, -90.0, 180.0, 90.0)  # deg, M1..M4


class Mixer:
    """Maps rotor speeds to body thrust/torques and back, with the rotor-speed limits."""

    def __init__(self, thrust_factor: float, drag_factor: float, arm_length: float,
                 omega_min: float, omega_max: float, frame: str = "plus"):
        if frame not in ("plus", "x"):
            raise ValueError(f"frame must be 'plus' or 'x', got {frame!r}")
        offset = 0.0 if frame == "plus" else 45.0
        b, d, l = thrust_factor, drag_factor, arm_length
        rows = [[b] * 4, [], [], []]
        for a_deg in PLUS_ANGLES:
            a = math.radians(a_deg + offset)
            x, y = l * math.cos(a), l * math.sin(a)
            # Snap sin/cos noise (~1e-17 l) to zero so the plus frame's zero entries are
            # exactly zero. The test is relative to l: rounding to a fixed number of decimals
            # would also truncate the nonzero entries (b l is ~1e-6..1e-9 N m s^2).
            rows[1].append(b * y if abs(y) > 1e-12 * l else 0.0)
            rows[2].append(-b * x if abs(x) > 1e-12 * l else 0.0)
        rows[3] = [d * s for s in SPIN]
        self.matrix = np.array(rows)                 # U = M @ W
        self.inverse = np.linalg.inv(self.matrix)    # W = M^-1 @ U
        self._m = tuple(tuple(r) for r in self.matrix.tolist())
        self._minv = tuple(tuple(r) for r in self.inverse.tolist())
        self.w_min = omega_min ** 2
        self.w_max = omega_max ** 2

    @classmethod
    def from_params(cls, p) -> "Mixer":
        return cls(p.thrust_factor, p.drag_factor, p.arm_length, p.omega_min, p.omega_max,
                   p.frame)

    def wrench(self, omega_sq) -> tuple:
        """(U1 N, U2, U3, U4 N m) produced by squared rotor speeds W (rad^2/s^2)."""
        return _mul(self._m, omega_sq)

    def omega_sq_unclipped(self, u) -> tuple:
        """Squared rotor speeds that produce U exactly (may be negative or too large)."""
        return _mul(self._minv, u)

    def allocate(self, u) -> tuple:
        """Rotor speeds (rad/s) for a command U, within [omega_min, omega_max].

        Returns (omega, saturated). Rotors cannot pull and cannot spin faster than
        omega_max, so when U is out of reach something must give. Torques keep priority
        over thrust: a common offset on every W_i changes U1 only (each torque row of M
        sums to zero), so the W_i are first shifted into range; if their spread alone is
        wider than the range, the torques are scaled down around the mean until it fits.
        Plain per-rotor clipping would instead turn a roll request into a yaw torque of
        d * (W difference), thousands of N m with the paper's d = 1.
        """
        w = self.omega_sq_unclipped(u)
        lo, hi = min(w), max(w)
        w_min, w_max = self.w_min, self.w_max
        saturated = lo < w_min or hi > w_max
        if saturated:
            spread = hi - lo
            if spread > w_max - w_min:
                mean = sum(w) / 4.0
                alpha = (w_max - w_min) / spread
                w = [mean + alpha * (wi - mean) for wi in w]
                lo, hi = min(w), max(w)
            if lo < w_min:
                w = [wi + (w_min - lo) for wi in w]
            elif hi > w_max:
                w = [wi - (hi - w_max) for wi in w]
        w0, w1, w2, w3 = w
        if not (w_min <= w0 <= w_max and w_min <= w1 <= w_max and w_min <= w2 <= w_max
                and w_min <= w3 <= w_max):
            # Rounding can leave a value a hair outside; sqrt of a tiny negative is an error.
            w = [min(w_max, max(w_min, wi)) for wi in w]
        sqrt = math.sqrt
        return (sqrt(w[0]), sqrt(w[1]), sqrt(w[2]), sqrt(w[3])), saturated


def _mul(m, v) -> tuple:
    """4x4 (row tuples) times a 4-vector, each row summed left to right."""
    v0, v1, v2, v3 = v
    return tuple(r[0] * v0 + r[1] * v1 + r[2] * v2 + r[3] * v3 for r in m)
