"""A composed graph (``fly --compose``, quad_bringup container): the same nodes in one
process and one executor fly the same flight, are seen by the ros2 tools as separate ones
are, and fail or die the way separate ones do."""
from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess

from cli import ros2
from flights import _cmd, cpu_hogs, fly
from harness import wait_for
from quad_bringup.graph import NODES, ContainerProcess, node_args, stop_all


def test_a_composed_flight_is_byte_identical_to_the_separate_one(tmp_path):
    p1, sep, s1 = fly(tmp_path, "separate", "--duration", "10", "--no-plots")
    p2, comp, s2 = fly(tmp_path, "composed", "--duration", "10", "--no-plots", "--compose")
    assert p1.returncode == 0 and p2.returncode == 0, (p1.stderr, p2.stderr)
    assert (sep / "flight.csv").read_bytes() == (comp / "flight.csv").read_bytes()
    assert s1["record"]["complete"] and s2["record"]["complete"]
    # The same nodes, each with its exit code, although one process held them all.
    assert s2["node_exit_codes"] == s1["node_exit_codes"]
    assert set(s2["node_exit_codes"].values()) == {0}
    assert list(s2["cpu_s"]) == ["quad_bringup/container", "launcher"]


def _composed_stack(graph):
    """plant (real time, so state flows), reference and backstepping in one container."""
    params = {"quad_sim": {"mode": "realtime", "duration": 0.0, "control_period": 0.02}}
    specs = [(pkg, exe, node_args(pkg, "tuned", params.get(pkg)))
             for pkg, exe, _ in NODES[:3]]
    proc = ContainerProcess(specs, graph.env, graph.log_dir)
    graph.procs.append(proc)
    n = graph.node
    wait_for(lambda: n.count_publishers("state") and n.count_publishers("reference_path")
             and ("backstepping", "/") in n.get_node_names_and_namespaces(), 60,
             "plant, reference and backstepping of the container in the graph")
    return proc


def test_the_ros2_tools_see_the_composed_nodes(graph):
    proc = _composed_stack(graph)
    for _ in range(4):            # a late discovery answer costs one more call
        res = ros2(graph.env, "node", "list")
        if {"/plant", "/reference", "/backstepping"} <= set(res.stdout.split()):
            break
    assert {"/plant", "/reference", "/backstepping"} <= set(res.stdout.split()), res.stdout
    res = ros2(graph.env, "param", "set", "/backstepping", "k1", "20.0")
    assert res.returncode == 0 and "Set parameter successful" in res.stdout, res
    res = ros2(graph.env, "param", "get", "/backstepping", "k1")
    assert "20.0" in res.stdout, res.stdout
    res = ros2(graph.env, "topic", "echo", "/state", "--once")
    assert res.returncode == 0 and "pose:" in res.stdout, res
    codes = stop_all([proc])
    assert codes == {f"{pkg}/{exe}": 0 for pkg, exe, _ in NODES[:3]}, codes
    assert proc.status()["failed"] is None


INJECT = '''
import os, sys
if os.path.basename(sys.argv[0]) == "container":
    import quad_core.loop_nodes as ln
    _orig, _calls = ln.AttitudeLoopNode._on_inputs, []
    def _on_inputs(self, stamp, m):
        _calls.append(stamp)
        if len(_calls) == 50:
            raise RuntimeError("injected fault in the attitude loop")
        return _orig(self, stamp, m)
    ln.AttitudeLoopNode._on_inputs = _on_inputs
'''


def test_a_node_that_raises_in_the_container_fails_the_flight_naming_it(tmp_path):
    """A bug in one node's callback (injected here into the MPC's, at its 50th step) ends
    the composed flight as node_died naming that node, with its traceback in the log; the
    other nodes do not hang."""
    inject = tmp_path / "inject"
    inject.mkdir()
    (inject / "sitecustomize.py").write_text(INJECT)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(inject), env.get("PYTHONPATH", "")])
    p = subprocess.run(_cmd(tmp_path, "raises", "--duration", "10", "--no-plots",
                            "--compose"), capture_output=True, text=True, timeout=300,
                       env=env)
    s = json.loads((tmp_path / "raises" / "summary.json").read_text())
    assert p.returncode == 1, p.stderr
    assert s["exit_status"] == "node_died", s["message"]
    assert s["message"] == ("quad_mpc/controller (node /mpc in quad_bringup/container) "
                            "exited with 1"), s["message"]
    assert s["node_exit_codes"]["quad_mpc/controller"] == 1
    assert s["node_exit_codes"]["quad_sim/plant"] == 0
    log = (tmp_path / "raises" / "logs" / "quad_bringup_container.log").read_text()
    assert "node /mpc (quad_mpc controller) raised" in log
    assert "RuntimeError: injected fault in the attitude loop" in log


def _children(pid: int) -> list:
    out = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) \
                    == pid:
                out.append(int(d.name))
        except (OSError, IndexError, ValueError):
            continue
    return out


def _running_with(text: str) -> list:
    out = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and text in (d / "cmdline").read_bytes().decode(errors="replace"):
                out.append(int(d.name))
        except OSError:
            continue
    return out


def test_kill_9_of_the_container_ends_the_flight_as_node_died(tmp_path):
    run = tmp_path / "killed"
    flier = subprocess.Popen(_cmd(tmp_path, "killed", "--duration", "120", "--no-plots",
                                  "--compose"), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: (run / "flight.csv").exists()
                 and len((run / "flight.csv").read_text().splitlines()) > 100, 120,
                 "the composed flight under way")
        (pid,) = _children(flier.pid)
        os.kill(pid, signal.SIGKILL)
        _, err = flier.communicate(timeout=60)
    finally:
        if flier.poll() is None:
            flier.kill()
    s = json.loads((run / "summary.json").read_text())
    assert flier.returncode == 1, err
    assert s["exit_status"] == "node_died", s["message"]
    assert s["message"].startswith("quad_bringup/container (holding quad_sim/plant, "), \
        s["message"]
    assert s["message"].endswith("exited with -9"), s["message"]
    assert set(s["node_exit_codes"].values()) == {-9}
    assert s["record"]["rows"] > 100
    # Nothing of the flight is left running (the container's command line names the
    # run folder: its status file and logs are there).
    wait_for(lambda: not _running_with(str(run)), 10, "no process of the flight left")


def test_a_composed_flight_under_two_cpu_hogs_and_an_intruder_is_the_separate_flight(
        tmp_path):
    """The record contract holds composed: two CPU hogs beside the container and a foreign
    publisher on state, reference, thrust and torque for 2 s, and the flight is still the
    separate graph's unloaded flight, byte for byte, with every step recorded."""
    from flights import fly_with_intruder
    args = ("--duration", "20")
    p, clean, s = fly(tmp_path, "clean", *args, "--no-plots")
    assert p.returncode == 0 and s["record"]["complete"], p.stderr[-2000:]
    with cpu_hogs(2):
        code, err, run, s = fly_with_intruder(tmp_path, "attacked",
                                               fly_args=(*args, "--compose"))
    assert code == 0, err
    assert s["exit_status"] == "finished" and s["record"]["complete"], s["record"]
    assert all(n == 2001 for n in s["record"]["mcap_stamps"].values()), s["record"]
    assert "/intruder" in s["record"]["foreign_publishers_seen"]
    assert (run / "flight.csv").read_bytes() == (clean / "flight.csv").read_bytes()


def test_every_node_is_built_and_torn_down_in_this_process_twice():
    """Each node of every loop, built in one process (this one) with its own arguments,
    seen in the graph, torn down without ending the process, and built again."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from quad_bringup.container import node_factory
    from quad_bringup.graph import graph_nodes, pick_domain_id, release_domain_id
    from quad_core.contract import ATTITUDE_LOOP, POSITION_LOOP, loop_names
    from quad_core.node_tools import destroy_node
    domain = pick_domain_id()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    specs = {spec for pos, att in zip(loop_names(POSITION_LOOP), loop_names(ATTITUDE_LOOP))
             for spec in graph_nodes(pos, att)}
    try:
        for _ in range(2):
            nodes = [node_factory(pkg, exe)(context=ctx, use_global_arguments=False,
                                            cli_args=["--ros-args",
                                                      *node_args(pkg, "tuned", None, "/c")])
                     for pkg, exe, _ in sorted(specs)]
            want = {name for _, _, name in specs}
            wait_for(lambda: want <= {n for n, ns in nodes[0].get_node_names_and_namespaces()
                                      if ns == "/c"}, 30, "every node in /c")
            for n in nodes:
                destroy_node(n)
            probe = rclpy.create_node("probe", context=ctx)
            wait_for(lambda: not want & {n for n, ns in probe.get_node_names_and_namespaces()
                                         if ns == "/c"}, 30, "every node gone")
            probe.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
        release_domain_id(domain)
