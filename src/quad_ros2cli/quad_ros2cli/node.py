"""``ros2 node info NODE`` with ros2node's output (ros2cli: ros2node/verb/info.py,
ros2node/api/__init__.py)."""
from __future__ import annotations

from quad_ros2cli.topic import LIST_SPIN_TIME, add_discovery_arguments

SECTIONS = ("Subscribers", "Publishers", "Service Servers", "Service Clients",
            "Action Servers", "Action Clients")
NONUNIQUE_WARNING = ('There are {num_nodes} nodes in the graph with the exact name '
                     '"{node_name}". You are seeing information about only one of them.')


def add_info_arguments(p) -> None:
    add_discovery_arguments(p)
    p.add_argument("node_name", help="Fully qualified node name to request information")
    p.add_argument("--include-hidden", action="store_true",
                   help="Display hidden topics, services, and actions as well")


def parse_node_name(node_name: str) -> tuple:
    """'/ns/name' (or 'name') -> (name, namespace) as ros2node splits it."""
    full = node_name if node_name.startswith("/") else "/" + node_name
    namespace, name = full.rsplit("/", 1)
    return name, namespace or "/"


def is_hidden_name(name: str) -> bool:
    """A name with any part starting with rclpy's hidden prefix '_'."""
    from rclpy.node import HIDDEN_NODE_PREFIX
    return any(part.startswith(HIDDEN_NODE_PREFIX) for part in name.split("/"))


def format_node_info(node_name: str, sections, include_hidden: bool = False) -> str:
    """ros2node's info text: the node name, then per section its header and one
    ``    name: type, type`` line per entry (an empty section prints an empty line).
    ``sections``: six lists of (name, [types]) in SECTIONS order."""
    lines = [node_name]
    for title, entries in zip(SECTIONS, sections):
        lines.append(f"  {title}:")
        shown = [f"    {n}: {', '.join(t)}" for n, t in entries
                 if include_hidden or not is_hidden_name(n)]
        lines.append("\n".join(shown))
    return "\n".join(lines) + "\n"


def node_sections(node, node_name: str) -> tuple:
    """The six (name, types) lists of a node as rclpy reports them."""
    from rclpy.action.graph import (
        get_action_client_names_and_types_by_node,
        get_action_server_names_and_types_by_node,
    )
    name, ns = parse_node_name(node_name)
    found = (node.get_subscriber_names_and_types_by_node(name, ns),
             node.get_publisher_names_and_types_by_node(name, ns),
             node.get_service_names_and_types_by_node(name, ns),
             node.get_client_names_and_types_by_node(name, ns),
             get_action_server_names_and_types_by_node(node, name, ns),
             get_action_client_names_and_types_by_node(node, name, ns))
    return tuple(tuple((n, tuple(t)) for n, t in entries) for entries in found)


def info_main(args):
    import sys

    from quad_ros2cli.session import QUIET_PERIOD, Session
    missing = f"Unable to find node '{args.node_name}'"
    with Session() as s:
        def count():
            return [n[2] for n in s.node_names(args.include_hidden)].count(args.node_name)

        if not s.wait_until(count, args.spin_time):
            return missing

        def sections():
            try:
                return node_sections(s.node, args.node_name)
            except Exception:  # noqa: BLE001 - rclpy: the node left the graph meanwhile
                return None
        # The node's endpoints are discovered after the node itself: wait until they settle.
        # As the list verbs: a late participant shows up at its next announcement (~3 s).
        info = s.settle(sections, at_least=LIST_SPIN_TIME, quiet=QUIET_PERIOD,
                        at_most=LIST_SPIN_TIME + args.spin_time)
        n = count()
    if info is None or not n:
        return missing
    if n > 1:
        print(NONUNIQUE_WARNING.format(num_nodes=n, node_name=args.node_name),
              file=sys.stderr)
    print(format_node_info(args.node_name, info, args.include_hidden), end="")
    return 0
