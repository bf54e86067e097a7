"""``ros2``: the everyday subset of ros2cli for a wheel-only ROS 2 Jazzy install.

ROS 2 Jazzy from PyPI wheels has no ros2cli (nor rosidl_runtime_py), so quad_ros2cli ships the
commands its users need, with ros2cli's command lines and output formats: run; topic list,
info, echo, hz, bw; param list, get, set, describe, dump, load; node list, info; service
list, type, call; pkg list, executables; interface show.

Run as ``python -m quad_ros2cli``; ``./quad setup`` installs the ``ros2`` launcher
(src/quad_ros2cli/scripts/ros2) into the virtual environment only when no real ros2cli is
there, and the launcher hands over to a real ``ros2`` whenever one is on PATH.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys

from quad_core.environment import RosEnvironmentError, check_ros_environment

SUBSET = ("wheel-only subset of ros2cli (package quad_ros2cli);\na real ROS 2 install's ros2cli "
          "takes precedence when it is on PATH")

DESCRIPTION = f"""\
ros2: the everyday commands of ros2cli for a ROS 2 Jazzy install from PyPI wheels.

This is NOT ros2cli: it is a {SUBSET}
(the launcher hands over to it). Same command lines and output formats as ros2cli,
for these verbs only:

  ros2 run PKG EXECUTABLE [args ...] [--ros-args ...]
  ros2 topic list [-t] [-c] [-v] | info TOPIC [-v] | bw TOPIC [--window N]
  ros2 topic echo TOPIC [TYPE] [--once] [--field F] [--qos-reliability R] [--qos-durability D]
  ros2 topic hz TOPIC [--window N]
  ros2 param list [NODE] | get NODE NAME | set NODE NAME VALUE | describe NODE NAME ...
  ros2 param dump NODE | load NODE FILE [--no-use-wildcard]
  ros2 node list [-a] [-c] | info NODE [--include-hidden]
  ros2 service list [-t] [-c] | type SERVICE | call SERVICE TYPE [VALUES] [-r N]
  ros2 pkg list | executables [PKG] [--full-path]
  ros2 interface show TYPE [--all-comments | --no-comments]

There is no daemon: each call spins a short-lived hidden node until the graph shows what
was asked (or --spin-time / --timeout passes)."""


def _subparser(sub, name, help_text, description=None):
    """A command's or verb's parser: its help, and as its description the same words (or
    ``description``) with the note that this is the subset."""
    return sub.add_parser(name, help=help_text,
                          description=f"{description or help_text}\n\n({SUBSET}.)",
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def _verb(sub, name, help_text, add_arguments, main):
    p = _subparser(sub, name, help_text)
    add_arguments(p)
    p.set_defaults(_main=main)
    return p


def _command(sub, name, help_text, hidden_flag=None):
    p = _subparser(sub, name, help_text)
    if hidden_flag:
        p.add_argument(hidden_flag[0], action="store_true", help=hidden_flag[1])
    p.set_defaults(_main=None, _parser=p)
    verbs = p.add_subparsers(
        title="Commands", metavar=f"Call `ros2 {name} <command> -h` for more detailed usage.")
    return verbs


def _joining(module, fn):
    """The verb ``module.fn`` for a verb that joins the graph: the environment must let
    rclpy start (`run` leaves that to the node it starts, pkg and interface read files
    only). Verbs import rclpy only when they run: help, usage errors and `run` stay fast."""
    def main(args):
        check_ros_environment()
        return getattr(module, fn)(args)
    return main


def _add_interface(sub) -> None:
    from quad_ros2cli import interface
    verbs = _command(sub, "interface", "Show information about ROS interfaces")
    _verb(verbs, "show", "Output the interface definition.", interface.add_show_arguments,
          interface.show_main)


def _add_node(sub) -> None:
    from quad_ros2cli import graph_lists, node
    verbs = _command(sub, "node", "Various node related sub-commands")
    _verb(verbs, "info", "Output information about a node.", node.add_info_arguments,
          _joining(node, "info_main"))
    _verb(verbs, "list", "Output a list of available nodes.",
          graph_lists.add_node_list_arguments, _joining(graph_lists, "node_list_main"))


def _add_param(sub) -> None:
    from quad_ros2cli import param
    verbs = _command(sub, "param", "Various param related sub-commands")
    _verb(verbs, "describe", "Show descriptive information about declared parameters.",
          param.add_describe_arguments, _joining(param, "describe_main"))
    _verb(verbs, "dump", "Show all of the parameters of a node in a YAML file format.",
          param.add_dump_arguments, _joining(param, "dump_main"))
    _verb(verbs, "get", "Get parameter.", param.add_get_arguments,
          _joining(param, "get_main"))
    _verb(verbs, "list", "Output a list of available parameters.",
          param.add_list_arguments, _joining(param, "list_main"))
    _verb(verbs, "load", "Load parameter file for a node.", param.add_load_arguments,
          _joining(param, "load_main"))
    _verb(verbs, "set", "Set parameter.", param.add_set_arguments,
          _joining(param, "set_main"))


def _add_pkg(sub) -> None:
    from quad_ros2cli import pkg
    verbs = _command(sub, "pkg", "Various package related sub-commands")
    _verb(verbs, "executables", "Output a list of package specific executables.",
          pkg.add_executables_arguments, pkg.executables_main)
    _verb(verbs, "list", "Output a list of available packages.", pkg.add_list_arguments,
          pkg.list_main)


def _add_run(sub) -> None:
    from quad_ros2cli import run
    p = _subparser(sub, "run", "Run a package specific executable",
                   "Run a package specific executable.")
    run.add_arguments(p)
    p.set_defaults(_main=run.main)


def _add_service(sub) -> None:
    from quad_ros2cli import graph_lists, service
    verbs = _command(sub, "service", "Various service related sub-commands",
                     ("--include-hidden-services", "Consider hidden services as well"))
    _verb(verbs, "call", "Call a service.", service.add_call_arguments,
          _joining(service, "call_main"))
    _verb(verbs, "list", "Output a list of available services.",
          graph_lists.add_service_list_arguments, _joining(graph_lists, "service_list_main"))
    _verb(verbs, "type", "Output a service's type.", service.add_type_arguments,
          _joining(service, "type_main"))


def _add_topic(sub) -> None:
    from quad_ros2cli import topic
    verbs = _command(sub, "topic", "Various topic related sub-commands",
                     ("--include-hidden-topics", "Consider hidden topics as well"))
    _verb(verbs, "bw", "Display bandwidth used by topic.", topic.add_bw_arguments,
          _joining(topic, "bw_main"))
    _verb(verbs, "echo", "Output messages from a topic.", topic.add_echo_arguments,
          _joining(topic, "echo_main"))
    _verb(verbs, "hz", "Print the average publishing rate to screen.",
          topic.add_hz_arguments, _joining(topic, "hz_main"))
    _verb(verbs, "info", "Print information about a topic.", topic.add_info_arguments,
          _joining(topic, "info_main"))
    _verb(verbs, "list", "Output a list of available topics.", topic.add_list_arguments,
          _joining(topic, "list_main"))


# The commands, in the order `ros2 --help` lists them.
COMMANDS = (_add_interface, _add_node, _add_param, _add_pkg, _add_run, _add_service,
            _add_topic)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ros2", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--use-python-default-buffering", action="store_true",
                        help="Do not force line buffering in stdout and instead use the "
                             "python default buffering")
    parser.set_defaults(_main=None, _parser=parser)
    sub = parser.add_subparsers(
        title="Commands", metavar="Call `ros2 <command> -h` for more detailed usage.")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv=None) -> int:
    """Exit code: 0, the verb's code, 1 with the error on stderr, 2 for a usage error or
    an environment rclpy cannot start in."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not args.use_python_default_buffering:
            sys.stdout.reconfigure(line_buffering=True)
        if args._main is None:
            args._parser.print_help()
            return 0
        rc = args._main(args)
    except RosEnvironmentError as e:
        print(f"ros2: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return int(signal.SIGINT)   # as ros2cli: interrupted outside a streaming verb
    except BrokenPipeError:
        # `ros2 topic echo /state | head`: the reader left; say nothing more.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (RuntimeError, TimeoutError) as e:
        rc = str(e)
    except Exception as e:  # no traceback for the user (QUAD_ROS2_DEBUG=1)
        if os.environ.get("QUAD_ROS2_DEBUG"):
            raise
        rc = f"ros2: unexpected error: {type(e).__name__}: {e}"
    if isinstance(rc, str):
        print(rc, file=sys.stderr)
        return 1
    return int(rc or 0)
