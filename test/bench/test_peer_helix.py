"""The peer benchmark's own logic, without RotorPy: the flight it flies is our default
flight's (helix, control period, start), its trajectory is our helix, its lock is pinned."""
from __future__ import annotations

from pathlib import Path
import sys

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import peer  # noqa: E402
from peer_rotorpy import HelixFlatOutputs  # noqa: E402
from quad_trajectory.trajectories import Helix  # noqa: E402
from stack_config import params  # noqa: E402

TIMES = (0.0, 0.37, 5.0, 12.5, 20.0, 199.9)


def test_the_spec_is_the_default_flight():
    spec = peer.flight_spec(20.0)
    ref, plant = params("quad_trajectory"), params("quad_sim")
    assert ref["trajectory"] == "paper_helix"
    for k in ("radius", "period", "climb_rate", "z0", "yaw"):
        assert spec["helix"][k] == pytest.approx(ref[k]), k
    assert spec["helix"]["center"] == list(ref.get("center", Helix().center))
    assert spec["control_period"] == pytest.approx(plant["control_period"])
    assert spec["initial_position"] == pytest.approx(plant["initial_position"])
    assert spec["duration"] == 20.0


def test_a_trajectory_other_than_the_helix_is_refused(tmp_path):
    f = tmp_path / "hover.yaml"
    f.write_text("/**:\n  ros__parameters:\n    trajectory: hover\n")
    with pytest.raises(ValueError, match="Hover"):
        peer.flight_spec(20.0, config=str(f))


@pytest.mark.parametrize("helix", [Helix(), Helix(radius=1.5, period=7.0, climb_rate=-0.2,
                                                  center=(0.5, -3.0), z0=1.0, yaw=0.4)])
def test_the_flat_outputs_are_our_helix(helix):
    flat = HelixFlatOutputs(**{k: getattr(helix, k) for k in
                               ("radius", "period", "climb_rate", "center", "z0", "yaw")})
    for t in TIMES:
        out, ref = flat.update(t), helix.sample(t)
        np.testing.assert_allclose(out["x"], ref.position, atol=1e-12)
        np.testing.assert_allclose(out["x_dot"], ref.velocity, atol=1e-12)
        np.testing.assert_allclose(out["x_ddot"], ref.acceleration, atol=1e-12)
        assert out["yaw"] == ref.yaw and out["yaw_dot"] == ref.yaw_rate == 0.0
        # Jerk and snap: central differences of the acceleration and the jerk.
        h = 1e-4
        jerk = (flat.update(t + h)["x_ddot"] - flat.update(t - h)["x_ddot"]) / (2 * h)
        snap = (flat.update(t + h)["x_dddot"] - flat.update(t - h)["x_dddot"]) / (2 * h)
        np.testing.assert_allclose(out["x_dddot"], jerk, atol=1e-6)
        np.testing.assert_allclose(out["x_ddddot"], snap, atol=1e-6)


def test_the_spec_helix_drives_the_flat_outputs():
    spec = peer.flight_spec(20.0)
    flat, ours = HelixFlatOutputs(**spec["helix"]), Helix()
    for t in TIMES:
        np.testing.assert_allclose(flat.update(t)["x"], ours.sample(t).position, atol=1e-12)


def test_the_peer_lock_is_pinned_and_shares_the_stacks_versions():
    pins = peer.lock_pins(peer.LOCK.read_text())
    assert pins["rotorpy"] == "3.0.0"
    stack = peer.lock_pins((peer.ROOT / "requirements.lock").read_text())
    shared = set(pins) & set(stack)
    assert {"numpy", "scipy", "matplotlib", "pyyaml"} <= shared
    assert {k: pins[k] for k in shared} == {k: stack[k] for k in shared}


@pytest.mark.parametrize("line", ["rotorpy", "numpy>=2", "scipy==1.17.1; python_version<'3'",
                                  "==1.0", "pandas=="])
def test_lock_pins_refuses_a_line_that_is_not_pinned(line):
    with pytest.raises(ValueError, match="not pinned"):
        peer.lock_pins(f"# comment\nnumpy==2.4.6\n{line}\n")
