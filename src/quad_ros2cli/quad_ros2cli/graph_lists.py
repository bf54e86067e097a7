"""``ros2 node list`` and ``ros2 service list`` with ros2node's / ros2service's output."""
from __future__ import annotations

import argparse

from quad_ros2cli.topic import LIST_SPIN_TIME, add_discovery_arguments


def add_node_list_arguments(p) -> None:
    add_discovery_arguments(p, LIST_SPIN_TIME, listing=True)
    p.add_argument("-a", "--all", action="store_true",
                   help="Display all nodes even hidden ones")
    p.add_argument("-c", "--count-nodes", action="store_true",
                   help="Only display the number of nodes discovered")


def add_service_list_arguments(p) -> None:
    add_discovery_arguments(p, LIST_SPIN_TIME, listing=True)
    p.add_argument("-t", "--show-types", action="store_true",
                   help="Additionally show the service type")
    p.add_argument("-c", "--count-services", action="store_true",
                   help="Only display the number of services discovered")
    # Also an option of `ros2 service`; SUPPRESS keeps that value when not given here.
    p.add_argument("--include-hidden-services", action="store_true",
                   default=argparse.SUPPRESS, help="Consider hidden services as well")


def node_list_main(args):
    from quad_ros2cli.session import Session
    with Session() as s:
        s.settle_graph(args.spin_time)
        names = sorted(n[2] for n in s.node_names(include_hidden=args.all))
    if args.count_nodes:
        print(len(names))
    elif names:
        print(*names, sep="\n")
    return 0


def service_list_main(args):
    from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

    from quad_ros2cli.session import Session
    with Session() as s:
        s.settle_graph(args.spin_time)
        services = sorted((n, t) for n, t in s.node.get_service_names_and_types()
                          if args.include_hidden_services or not topic_or_service_is_hidden(n))
    if args.count_services:
        print(len(services))
    else:
        for name, types in services:
            print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0
