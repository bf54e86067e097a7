"""Two quadcopters in one ROS graph, under /quad1 and /quad2: no crosstalk, own clocks."""
from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from std_srvs.srv import Trigger

from harness import wait_for
from quad_backstepping.backstepping import BacksteppingController
from quad_sim.inprocess import fly
from quad_mpc.mpc import LpvMpc
from quad_sim.plant import Plant
from quad_sim.vehicle import PAPER
from quad_trajectory.trajectories import Helix
from stack_config import tuned_gains, tuned_mpc
from quad_bringup.metrics import COLUMNS
from quad_core.qos import QOS_LATCHED
from quad_bringup.recorder import FlightRecorder

C = {c: i for i, c in enumerate(COLUMNS)}
GAINS = tuned_gains()


def test_two_namespaced_vehicles_fly_at_once_without_crosstalk(graph):
    vehicles = {
        "/quad1": dict(reference={}, plant={}),                       # the paper helix
        "/quad2": dict(reference={"trajectory": "hover", "step_position": "[5.0, -3.0, 4.0]"},
                       plant={"initial_position": "[4.0, -3.0, 3.0]"}),
    }
    status, rec = {}, {}
    for ns, v in vehicles.items():
        graph.node.create_subscription(
            DiagnosticStatus, f"{ns}/status",
            lambda m, ns=ns: status.__setitem__(ns, {kv.key: kv.value for kv in m.values}),
            QOS_LATCHED)
        rec[ns] = FlightRecorder(graph.node, prefix=f"{ns}/")
        graph.start_stack(plant={"duration": 3.0, "autostart": "false", **v["plant"]},
                          reference=v["reference"] or None, namespace=ns)
    wait_for(lambda: all(r.connected() for r in rec.values()), 60, "both graphs connected")
    # Each plant publishes its own clock; nobody publishes the global /clock.
    clocks = ("/quad1/clock", "/quad2/clock")
    wait_for(lambda: all(graph.node.count_publishers(c) == 1 for c in clocks), 20,
             "a clock publisher per vehicle")
    topics = dict(graph.node.get_topic_names_and_types())
    assert all(topics[c] == ["rosgraph_msgs/msg/Clock"] for c in clocks)
    assert graph.node.count_publishers("/clock") == 0
    for ns in vehicles:
        res = graph.call(Trigger, f"{ns}/plant/reset", Trigger.Request())
        assert res.success, res.message
    wait_for(lambda: all(status.get(ns, {}).get("outcome") == "finished"
                         for ns in vehicles), 120, "both episodes finished")
    # Volatile topics: a step the recorders' readers were matched too late for is asked
    # again from its publisher (FlightRecorder.repair), as the launcher's recorder does.
    wait_for(lambda: all(not r.repair(0, 3_000_000_000, 10_000_000) for r in rec.values()),
             30, "every message of both flights")
    codes = graph.stop()
    assert set(codes.values()) == {0}, codes

    t1, t2 = rec["/quad1"].table(), rec["/quad2"].table()
    assert len(t1) == len(t2) == 301
    for ns in vehicles:
        assert int(status[ns]["steps"]) == 300 and int(status[ns]["refused_inputs"]) == 0
    # Each vehicle flew its own reference from its own start ...
    assert tuple(t1[0, [C["x"], C["y"], C["z"]]]) == (0.0, 0.0, -1.0)
    assert tuple(t2[0, [C["x"], C["y"], C["z"]]]) == (4.0, -3.0, 3.0)
    assert tuple(np.round(t1[0, [C["x_ref"], C["y_ref"], C["z_ref"]]], 9)) == (2.0, 0.0, 2.0)
    assert np.all(t2[:, [C["x_ref"], C["y_ref"], C["z_ref"]]] == (5.0, -3.0, 4.0))
    # ... and tracked it: paired with the other vehicle's messages it could not.
    err2 = np.abs(t2[:, [C["x"], C["y"], C["z"]]] - (5.0, -3.0, 4.0))[t2[:, C["t"]] >= 2.5]
    assert err2.max() < 0.01
    # quad1 flew the flight of the same objects composed in one process: to the loop's
    # round-off floor. The messages round in the last bits (the first difference is 6e-14 N
    # of thrust at step 55 here) and the saturated start amplifies that to ~1e-7 m; any
    # crosstalk would cost millimetres.
    solo = fly(Plant(PAPER), Helix(), BacksteppingController(PAPER.mass, PAPER.gravity, GAINS),
               LpvMpc(tuned_mpc()), 3.0, 0.01)
    np.testing.assert_allclose(t1[:, [C["x"], C["y"], C["z"]]], np.asarray(solo.pos),
                               rtol=0, atol=1e-6)
